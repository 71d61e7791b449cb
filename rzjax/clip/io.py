"""Reading source checkpoints and reading/writing converted rzjax CLIP files (host side).

A converted model is a folder with `params.safetensors` (flat "visual.blocks.qkv_w"-style keys,
float32, the config also stored in the file's metadata), `config.json`, and the tokenizer files
of the source when it had any.
"""

from __future__ import annotations

import json
import os
import shutil

import numpy as np

from rzjax.clip.config import CLIPConfig

PARAMS_FILE = "params.safetensors"
CONFIG_FILE = "config.json"
TOKENIZER_FILES = ("tokenizer.json", "vocab.json", "merges.txt", "bpe_simple_vocab_16e6.txt.gz")
# Weight files looked for in a source folder, in order.
WEIGHT_FILES = ("open_clip_model.safetensors", "model.safetensors",
                "open_clip_pytorch_model.bin", "pytorch_model.bin")


def flatten(tree: dict, prefix: str = "") -> dict[str, np.ndarray]:
    """{'a': {'b': x}} -> {'a.b': x}."""
    out = {}
    for k, v in tree.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def unflatten(flat: dict) -> dict:
    """Inverse of `flatten`."""
    tree: dict = {}
    for key, v in flat.items():
        node = tree
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = v
    return tree


def read_state_dict(path: str, *, allow_pickle: bool = False) -> dict[str, np.ndarray]:
    """Tensors of a .safetensors file, or of a PyTorch .bin/.pt when `allow_pickle` is set."""
    if not os.path.isfile(path):
        raise FileNotFoundError(f"checkpoint file not found: {path}")
    if path.endswith(".safetensors"):
        from safetensors.numpy import load_file

        try:
            return load_file(path)
        except Exception as e:  # bf16 tensors cannot be read by numpy; go through torch
            try:
                from safetensors.torch import load_file as load_torch
            except ImportError:
                raise ValueError(f"cannot read {path} with numpy ({e}); install torch") from e
            return {k: v.float().numpy() for k, v in load_torch(path).items()}
    if path.endswith((".bin", ".pt", ".pth")):
        if not allow_pickle:
            raise ValueError(
                f"{path} is a pickle (PyTorch) file, which can run code when loaded; pass "
                "allow_pickle=True (CLI: --allow-pickle) if you trust it, or use .safetensors"
            )
        try:
            import torch
        except ImportError as e:
            raise ImportError(f"reading {path} needs torch installed") from e
        sd = torch.load(path, map_location="cpu", weights_only=True)
        if isinstance(sd, dict) and "state_dict" in sd:
            sd = sd["state_dict"]
        return {k: v.float().numpy() if v.is_floating_point() else v.numpy()
                for k, v in sd.items()}
    raise ValueError(f"unsupported checkpoint type {path!r}: expected .safetensors or .bin")


def source_hints(directory: str) -> dict:
    """activation / head counts declared by a transformers config.json or open_clip_config.json."""
    hints: dict = {}
    hf = os.path.join(directory, "config.json")
    if os.path.exists(hf):
        with open(hf) as f:
            cfg = json.load(f)
        if "vision_config" in cfg or "text_config" in cfg:
            vc, tc = cfg.get("vision_config", {}), cfg.get("text_config", {})
            act = vc.get("hidden_act") or tc.get("hidden_act")
            if act:
                hints["activation"] = "gelu" if act == "gelu" else act
            if vc.get("num_attention_heads"):
                hints["vision_heads"] = int(vc["num_attention_heads"])
            if tc.get("num_attention_heads"):
                hints["text_heads"] = int(tc["num_attention_heads"])
    oc = os.path.join(directory, "open_clip_config.json")
    if os.path.exists(oc):
        with open(oc) as f:
            mc = json.load(f).get("model_cfg", {})
        if "quick_gelu" in mc:
            hints["activation"] = "quick_gelu" if mc["quick_gelu"] else "gelu"
        vcfg, tcfg = mc.get("vision_cfg", {}), mc.get("text_cfg", {})
        if vcfg.get("width") and vcfg.get("head_width"):
            hints["vision_heads"] = int(vcfg["width"]) // int(vcfg["head_width"])
        if tcfg.get("heads"):
            hints["text_heads"] = int(tcfg["heads"])
    return hints


def save_converted(out_dir: str, params: dict, config: CLIPConfig, *, source: dict | None = None,
                   tokenizer_dir: str | None = None) -> str:
    """Write params.safetensors + config.json (+ tokenizer files) into `out_dir`; returns it."""
    from safetensors.numpy import save_file

    os.makedirs(out_dir, exist_ok=True)
    meta = {"config": config.to_dict(), "source": source or {}, "format": "rzjax-clip-v1"}
    flat = {k: np.array(v, np.float32, order="C") for k, v in flatten(params).items()}
    tmp = os.path.join(out_dir, PARAMS_FILE + ".tmp")
    save_file(flat, tmp, metadata={"rzjax": json.dumps(meta)})
    os.replace(tmp, os.path.join(out_dir, PARAMS_FILE))
    with open(os.path.join(out_dir, CONFIG_FILE), "w") as f:
        json.dump(meta, f, indent=2)
    if tokenizer_dir:
        for name in TOKENIZER_FILES:
            src = os.path.join(tokenizer_dir, name)
            if os.path.exists(src) and os.path.abspath(src) != os.path.abspath(
                    os.path.join(out_dir, name)):
                shutil.copyfile(src, os.path.join(out_dir, name))
    return out_dir


def is_converted(directory: str) -> bool:
    """True when `directory` holds a converted rzjax model."""
    return all(os.path.isfile(os.path.join(directory, f)) for f in (PARAMS_FILE, CONFIG_FILE))


def load_converted(directory: str) -> tuple[dict, CLIPConfig, dict]:
    """(params as numpy float32, config, metadata) of a converted folder; checks every key."""
    from safetensors.numpy import load_file

    from rzjax.clip.model import param_shapes

    if not is_converted(directory):
        raise FileNotFoundError(f"no converted rzjax CLIP model in {directory} "
                                f"(expected {PARAMS_FILE} and {CONFIG_FILE})")
    with open(os.path.join(directory, CONFIG_FILE)) as f:
        meta = json.load(f)
    config = CLIPConfig.from_dict(meta["config"])
    flat = load_file(os.path.join(directory, PARAMS_FILE))
    want = flatten(param_shapes(config))
    missing, extra = sorted(set(want) - set(flat)), sorted(set(flat) - set(want))
    if missing or extra:
        raise ValueError(f"{directory}: converted file does not match {config.name}: "
                         f"missing {missing[:10]}, unexpected {extra[:10]}")
    for k, shape in want.items():
        if tuple(flat[k].shape) != tuple(shape):
            raise ValueError(f"{directory}: {k} has shape {list(flat[k].shape)}, "
                             f"expected {list(shape)}")
    return unflatten(flat), config, meta
