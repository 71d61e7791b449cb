"""Shared helpers for the CLIP tests: random transformers CLIPModels and OpenAI-named copies."""

from __future__ import annotations

import numpy as np

from rzjax.clip.config import CLIPConfig


def hf_config(config: CLIPConfig):
    """transformers CLIPConfig with the same architecture as `config`."""
    from transformers import CLIPConfig as HFConfig

    common = dict(hidden_act=config.activation, layer_norm_eps=config.ln_eps)
    return HFConfig(
        text_config=dict(
            hidden_size=config.text_width, intermediate_size=config.mlp_ratio * config.text_width,
            num_hidden_layers=config.text_layers, num_attention_heads=config.text_heads,
            max_position_embeddings=config.context_length, vocab_size=config.vocab_size,
            eos_token_id=49407, bos_token_id=49406, pad_token_id=1, **common),
        vision_config=dict(
            hidden_size=config.vision_width,
            intermediate_size=config.mlp_ratio * config.vision_width,
            num_hidden_layers=config.vision_layers, num_attention_heads=config.vision_heads,
            image_size=config.image_size, patch_size=config.patch_size, **common),
        projection_dim=config.embed_dim,
    )


def random_hf_model(config: CLIPConfig, seed: int = 0):
    """A transformers CLIPModel with every tensor (LN and biases included) randomised."""
    import torch
    from transformers import CLIPModel

    with torch.device("meta"):  # skip transformers' slow init; every tensor is set below
        model = CLIPModel(hf_config(config))
    model = model.to_empty(device="cpu").eval()
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, buf in model.named_buffers():
            if name.endswith("position_ids"):
                buf.copy_(torch.arange(buf.shape[-1]).expand_as(buf))
            else:
                raise AssertionError(f"unexpected buffer {name}: initialise it here")
        for name, p in model.named_parameters():
            noise = torch.empty(p.shape).normal_(generator=gen)
            if name == "logit_scale":
                p.fill_(np.log(1 / 0.07))
            elif "norm" in name and name.endswith("weight"):
                p.copy_(1.0 + 0.1 * noise)
            elif name.endswith("bias"):
                p.copy_(0.02 * noise)
            elif p.ndim >= 2 and "embedding" not in name:
                p.copy_(noise * (np.prod(p.shape[1:]) ** -0.5))
            else:
                p.copy_(noise * (p.shape[-1] ** -0.5))
    return model


def hf_state_dict(model) -> dict[str, np.ndarray]:
    """numpy copy of a torch model's state dict."""
    return {k: v.detach().cpu().numpy().copy() for k, v in model.state_dict().items()}


def hf_to_openai_names(sd: dict, config: CLIPConfig) -> dict[str, np.ndarray]:
    """The same weights under OpenAI/open_clip key names (fused in_proj, [in,out] projections)."""
    out = {
        "visual.conv1.weight": sd["vision_model.embeddings.patch_embedding.weight"],
        "visual.class_embedding": sd["vision_model.embeddings.class_embedding"],
        "visual.positional_embedding": sd["vision_model.embeddings.position_embedding.weight"],
        "visual.proj": sd["visual_projection.weight"].T.copy(),
        "token_embedding.weight": sd["text_model.embeddings.token_embedding.weight"],
        "positional_embedding": sd["text_model.embeddings.position_embedding.weight"],
        "text_projection": sd["text_projection.weight"].T.copy(),
        "logit_scale": sd["logit_scale"],
    }
    for src, dst in (("vision_model.pre_layrnorm", "visual.ln_pre"),
                     ("vision_model.post_layernorm", "visual.ln_post"),
                     ("text_model.final_layer_norm", "ln_final")):
        for t in ("weight", "bias"):
            out[f"{dst}.{t}"] = sd[f"{src}.{t}"]
    towers = (("vision_model.encoder.layers", "visual.transformer.resblocks", config.vision_layers),
              ("text_model.encoder.layers", "transformer.resblocks", config.text_layers))
    for hf, oa, layers in towers:
        for i in range(layers):
            h, o = f"{hf}.{i}.", f"{oa}.{i}."
            for t in ("weight", "bias"):
                out[f"{o}attn.in_proj_{t}"] = np.concatenate(
                    [sd[f"{h}self_attn.{n}_proj.{t}"] for n in "qkv"])
                out[f"{o}attn.out_proj.{t}"] = sd[f"{h}self_attn.out_proj.{t}"]
                out[f"{o}ln_1.{t}"] = sd[f"{h}layer_norm1.{t}"]
                out[f"{o}ln_2.{t}"] = sd[f"{h}layer_norm2.{t}"]
                out[f"{o}mlp.c_fc.{t}"] = sd[f"{h}mlp.fc1.{t}"]
                out[f"{o}mlp.c_proj.{t}"] = sd[f"{h}mlp.fc2.{t}"]
    return {k: np.array(v, order="C") for k, v in out.items()}  # keeps 0-d logit_scale 0-d


def random_tokens(n: int, seed: int = 0, context_length: int = 77) -> np.ndarray:
    """Token arrays shaped like tokenizer output (SOT, random ids, EOT, zero padding)."""
    rng = np.random.default_rng(seed)
    toks = np.zeros((n, context_length), np.int32)
    for i in range(n):
        length = int(rng.integers(1, context_length - 1))
        toks[i, 0] = 49406
        toks[i, 1 : length + 1] = rng.integers(0, 49406, length)
        toks[i, length + 1] = 49407
    toks[-1, :] = np.r_[49406, rng.integers(0, 49406, context_length - 2), 49407]  # full length
    return toks


def hf_reference(model, pixels_nhwc: np.ndarray, tokens: np.ndarray):
    """(image_emb, text_emb, logits) of the transformers model, normalised, float64 numpy."""
    import torch

    with torch.no_grad():
        px = torch.from_numpy(np.ascontiguousarray(pixels_nhwc.transpose(0, 3, 1, 2)))
        ids = torch.from_numpy(tokens.astype(np.int64))
        out = model(input_ids=ids, pixel_values=px)
    img = out.image_embeds.double().numpy()
    txt = out.text_embeds.double().numpy()
    return img, txt, out.logits_per_image.double().numpy()
