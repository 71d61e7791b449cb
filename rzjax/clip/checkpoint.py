"""Map OpenAI/open_clip and transformers CLIPModel state dicts to rzjax parameters.

Both layouts store Linear weights as [out, in]; rzjax stores [in, out]. OpenAI keeps q, k, v fused
(`in_proj_weight`, rows q|k|v), transformers splits them; OpenAI's `visual.proj` and
`text_projection` are already [in, out], transformers' projections are [out, in].
"""

from __future__ import annotations

import dataclasses

import numpy as np

from rzjax.clip.config import CLIPConfig, config_names, get_config

# Buffers some checkpoints carry that are not parameters.
IGNORED_KEYS = frozenset({
    "input_resolution", "context_length", "vocab_size", "attn_mask",
    "text_model.embeddings.position_ids", "vision_model.embeddings.position_ids",
})
_SHAPE_FIELDS = ("image_size", "patch_size", "vision_width", "vision_layers", "vision_heads",
                 "text_width", "text_layers", "text_heads", "embed_dim", "context_length",
                 "vocab_size")


class CheckpointError(ValueError):
    """A checkpoint does not match the expected CLIP layout (names the key and shapes)."""


def detect_format(sd: dict) -> str:
    """'openai' (OpenAI / open_clip names) or 'hf' (transformers CLIPModel names)."""
    if "visual.conv1.weight" in sd:
        return "openai"
    if "vision_model.embeddings.patch_embedding.weight" in sd:
        return "hf"
    raise CheckpointError(
        "unrecognised CLIP checkpoint: neither 'visual.conv1.weight' (OpenAI/open_clip) nor "
        "'vision_model.embeddings.patch_embedding.weight' (transformers) is present; first keys: "
        f"{sorted(sd)[:8]}; pass a CLIP ViT checkpoint (OpenAI/open_clip or transformers)"
    )


def _count_layers(sd: dict, prefix: str) -> int:
    idx = {int(k[len(prefix):].split(".")[0]) for k in sd if k.startswith(prefix)}
    return max(idx) + 1 if idx else 0


def _shape(sd, key) -> tuple:
    if key not in sd:
        raise CheckpointError(f"missing key {key!r} needed to infer the model configuration")
    return tuple(sd[key].shape)


def infer_config(sd: dict, fmt: str, *, name: str | None = None, activation: str | None = None,
                 vision_heads: int | None = None, text_heads: int | None = None) -> CLIPConfig:
    """Architecture from tensor shapes (heads default to width // 64, as OpenAI's build_model)."""
    if fmt == "openai":
        vw, _, p, _ = _shape(sd, "visual.conv1.weight")
        vt = _shape(sd, "visual.positional_embedding")[0]
        vl = _count_layers(sd, "visual.transformer.resblocks.")
        vocab, tw = _shape(sd, "token_embedding.weight")
        ctx = _shape(sd, "positional_embedding")[0]
        tl = _count_layers(sd, "transformer.resblocks.")
        embed = _shape(sd, "visual.proj")[1]
    else:
        vw, _, p, _ = _shape(sd, "vision_model.embeddings.patch_embedding.weight")
        vt = _shape(sd, "vision_model.embeddings.position_embedding.weight")[0]
        vl = _count_layers(sd, "vision_model.encoder.layers.")
        vocab, tw = _shape(sd, "text_model.embeddings.token_embedding.weight")
        ctx = _shape(sd, "text_model.embeddings.position_embedding.weight")[0]
        tl = _count_layers(sd, "text_model.encoder.layers.")
        embed = _shape(sd, "visual_projection.weight")[0]
    grid = round((vt - 1) ** 0.5)
    if grid * grid + 1 != vt:
        raise CheckpointError(f"vision positional embedding has {vt} rows, not grid**2 + 1")
    dims = dict(image_size=grid * p, patch_size=p, vision_width=vw, vision_layers=vl,
                vision_heads=vision_heads or max(vw // 64, 1), text_width=tw, text_layers=tl,
                text_heads=text_heads or max(tw // 64, 1), embed_dim=embed, context_length=ctx,
                vocab_size=vocab)
    if name is not None:
        ref = get_config(name)
        if vision_heads is None:
            dims["vision_heads"] = ref.vision_heads
        if text_heads is None:
            dims["text_heads"] = ref.text_heads
        diff = {f: (dims[f], getattr(ref, f)) for f in _SHAPE_FIELDS if dims[f] != getattr(ref, f)}
        if diff:
            raise CheckpointError(
                f"checkpoint does not match {name}: (checkpoint, expected) = {diff}"
            )
        return dataclasses.replace(ref, activation=activation or ref.activation,
                                   random_fixture=False)
    for known in config_names():
        ref = get_config(known)
        if not ref.random_fixture and all(dims[f] == getattr(ref, f) for f in _SHAPE_FIELDS):
            return dataclasses.replace(ref, activation=activation or ref.activation)
    return CLIPConfig(name=f"custom-vit-w{vw}-p{p}-l{vl}", activation=activation or "quick_gelu",
                      **dims)


def _block_keys(prefix: str, fmt: str, w: int, m: int) -> dict:
    if fmt == "openai":
        spec = {"ln_1.weight": (w,), "ln_1.bias": (w,), "attn.in_proj_weight": (3 * w, w),
                "attn.in_proj_bias": (3 * w,), "attn.out_proj.weight": (w, w),
                "attn.out_proj.bias": (w,), "ln_2.weight": (w,), "ln_2.bias": (w,),
                "mlp.c_fc.weight": (m, w), "mlp.c_fc.bias": (m,), "mlp.c_proj.weight": (w, m),
                "mlp.c_proj.bias": (w,)}
    else:
        spec = {"layer_norm1.weight": (w,), "layer_norm1.bias": (w,),
                **{f"self_attn.{n}_proj.{t}": (w, w) if t == "weight" else (w,)
                   for n in ("q", "k", "v", "out") for t in ("weight", "bias")},
                "layer_norm2.weight": (w,), "layer_norm2.bias": (w,), "mlp.fc1.weight": (m, w),
                "mlp.fc1.bias": (m,), "mlp.fc2.weight": (w, m), "mlp.fc2.bias": (w,)}
    return {prefix + k: v for k, v in spec.items()}


def expected_keys(config: CLIPConfig, fmt: str) -> dict[str, tuple]:
    """Every key of a `fmt` checkpoint for `config`, with its shape."""
    vw, tw, e, p = config.vision_width, config.text_width, config.embed_dim, config.patch_size
    vm, tm = config.mlp_ratio * vw, config.mlp_ratio * tw
    out: dict[str, tuple] = {}
    if fmt == "openai":
        out.update({"visual.conv1.weight": (vw, 3, p, p), "visual.class_embedding": (vw,),
                    "visual.positional_embedding": (config.vision_tokens, vw),
                    "visual.ln_pre.weight": (vw,), "visual.ln_pre.bias": (vw,),
                    "visual.ln_post.weight": (vw,), "visual.ln_post.bias": (vw,),
                    "visual.proj": (vw, e),
                    "token_embedding.weight": (config.vocab_size, tw),
                    "positional_embedding": (config.context_length, tw),
                    "ln_final.weight": (tw,), "ln_final.bias": (tw,),
                    "text_projection": (tw, e), "logit_scale": ()})
        vis, txt = "visual.transformer.resblocks.{}.", "transformer.resblocks.{}."
    else:
        v, t = "vision_model.", "text_model."
        out.update({v + "embeddings.patch_embedding.weight": (vw, 3, p, p),
                    v + "embeddings.class_embedding": (vw,),
                    v + "embeddings.position_embedding.weight": (config.vision_tokens, vw),
                    v + "pre_layrnorm.weight": (vw,), v + "pre_layrnorm.bias": (vw,),
                    v + "post_layernorm.weight": (vw,), v + "post_layernorm.bias": (vw,),
                    "visual_projection.weight": (e, vw),
                    t + "embeddings.token_embedding.weight": (config.vocab_size, tw),
                    t + "embeddings.position_embedding.weight": (config.context_length, tw),
                    t + "final_layer_norm.weight": (tw,), t + "final_layer_norm.bias": (tw,),
                    "text_projection.weight": (e, tw), "logit_scale": ()})
        vis, txt = v + "encoder.layers.{}.", t + "encoder.layers.{}."
    for i in range(config.vision_layers):
        out.update(_block_keys(vis.format(i), fmt, vw, vm))
    for i in range(config.text_layers):
        out.update(_block_keys(txt.format(i), fmt, tw, tm))
    return out


def check_keys(sd: dict, config: CLIPConfig, fmt: str) -> None:
    """Raise CheckpointError naming missing/extra keys and wrong shapes."""
    want = expected_keys(config, fmt)
    have = {k for k in sd if k not in IGNORED_KEYS}
    missing = sorted(set(want) - have)
    extra = sorted(have - set(want))
    problems = []
    if missing:
        problems.append("missing keys: " + ", ".join(f"{k} {list(want[k])}" for k in missing[:10])
                        + (f" (+{len(missing) - 10} more)" if len(missing) > 10 else ""))
    if extra:
        problems.append("unexpected keys: " + ", ".join(
            f"{k} {list(np.shape(sd[k]))}" for k in extra[:10])
            + (f" (+{len(extra) - 10} more)" if len(extra) > 10 else ""))
    for k in sorted(set(want) & have):
        if tuple(np.shape(sd[k])) != want[k] and not (k == "logit_scale" and np.size(sd[k]) == 1):
            problems.append(f"key {k} has shape {list(np.shape(sd[k]))}, expected {list(want[k])}")
    if problems:
        raise CheckpointError(f"{fmt} checkpoint does not match {config.name}: "
                              + "; ".join(problems))


def _ln(sd, prefix):
    return {"scale": sd[prefix + "weight"], "bias": sd[prefix + "bias"]}


def _stack_ln(sd, prefixes):
    return {"scale": np.stack([sd[p + "weight"] for p in prefixes]),
            "bias": np.stack([sd[p + "bias"] for p in prefixes])}


def _blocks(sd, fmt: str, prefix: str, layers: int) -> dict:
    pre = [prefix.format(i) for i in range(layers)]

    def stack(fn):
        return np.stack([fn(p) for p in pre])

    if fmt == "openai":
        return {
            "ln1": _stack_ln(sd, [p + "ln_1." for p in pre]),
            "qkv_w": stack(lambda p: sd[p + "attn.in_proj_weight"].T),
            "qkv_b": stack(lambda p: sd[p + "attn.in_proj_bias"]),
            "out_w": stack(lambda p: sd[p + "attn.out_proj.weight"].T),
            "out_b": stack(lambda p: sd[p + "attn.out_proj.bias"]),
            "ln2": _stack_ln(sd, [p + "ln_2." for p in pre]),
            "fc1_w": stack(lambda p: sd[p + "mlp.c_fc.weight"].T),
            "fc1_b": stack(lambda p: sd[p + "mlp.c_fc.bias"]),
            "fc2_w": stack(lambda p: sd[p + "mlp.c_proj.weight"].T),
            "fc2_b": stack(lambda p: sd[p + "mlp.c_proj.bias"]),
        }
    a = "self_attn."
    return {
        "ln1": _stack_ln(sd, [p + "layer_norm1." for p in pre]),
        "qkv_w": stack(lambda p: np.concatenate(
            [sd[f"{p}{a}{n}_proj.weight"].T for n in "qkv"], axis=1)),
        "qkv_b": stack(lambda p: np.concatenate([sd[f"{p}{a}{n}_proj.bias"] for n in "qkv"])),
        "out_w": stack(lambda p: sd[p + a + "out_proj.weight"].T),
        "out_b": stack(lambda p: sd[p + a + "out_proj.bias"]),
        "ln2": _stack_ln(sd, [p + "layer_norm2." for p in pre]),
        "fc1_w": stack(lambda p: sd[p + "mlp.fc1.weight"].T),
        "fc1_b": stack(lambda p: sd[p + "mlp.fc1.bias"]),
        "fc2_w": stack(lambda p: sd[p + "mlp.fc2.weight"].T),
        "fc2_b": stack(lambda p: sd[p + "mlp.fc2.bias"]),
    }


def _patch_w(conv):
    # OIHW conv kernel -> rows in (row, col, channel) order, matching the NHWC patch reshape.
    return np.transpose(conv, (2, 3, 1, 0)).reshape(-1, conv.shape[0])


def state_dict_to_params(sd: dict, config: CLIPConfig, fmt: str | None = None) -> dict:
    """Convert a checked state dict (numpy arrays) to the rzjax nested-dict params (float32)."""
    fmt = fmt or detect_format(sd)
    check_keys(sd, config, fmt)
    sd = {k: np.asarray(v, dtype=np.float32) for k, v in sd.items() if k not in IGNORED_KEYS}
    if fmt == "openai":
        visual = {
            "patch_w": _patch_w(sd["visual.conv1.weight"]),
            "class_emb": sd["visual.class_embedding"],
            "pos_emb": sd["visual.positional_embedding"],
            "ln_pre": _ln(sd, "visual.ln_pre."),
            "blocks": _blocks(sd, fmt, "visual.transformer.resblocks.{}.", config.vision_layers),
            "ln_post": _ln(sd, "visual.ln_post."),
            "proj": sd["visual.proj"],
        }
        text = {
            "token_emb": sd["token_embedding.weight"],
            "pos_emb": sd["positional_embedding"],
            "blocks": _blocks(sd, fmt, "transformer.resblocks.{}.", config.text_layers),
            "ln_final": _ln(sd, "ln_final."),
            "proj": sd["text_projection"],
        }
    else:
        v, t = "vision_model.", "text_model."
        visual = {
            "patch_w": _patch_w(sd[v + "embeddings.patch_embedding.weight"]),
            "class_emb": sd[v + "embeddings.class_embedding"],
            "pos_emb": sd[v + "embeddings.position_embedding.weight"],
            "ln_pre": _ln(sd, v + "pre_layrnorm."),
            "blocks": _blocks(sd, fmt, v + "encoder.layers.{}.", config.vision_layers),
            "ln_post": _ln(sd, v + "post_layernorm."),
            "proj": sd["visual_projection.weight"].T,
        }
        text = {
            "token_emb": sd[t + "embeddings.token_embedding.weight"],
            "pos_emb": sd[t + "embeddings.position_embedding.weight"],
            "blocks": _blocks(sd, fmt, t + "encoder.layers.{}.", config.text_layers),
            "ln_final": _ln(sd, t + "final_layer_norm."),
            "proj": sd["text_projection.weight"].T,
        }
    tree = {"visual": visual, "text": text, "logit_scale": sd["logit_scale"].reshape(())}
    return _contiguous(tree)


def _contiguous(tree):
    if isinstance(tree, dict):
        return {k: _contiguous(v) for k, v in tree.items()}
    return np.array(tree, dtype=np.float32, order="C")  # keeps 0-d arrays 0-d
