"""Reading source checkpoints and reading/writing converted rzjax CLIP files (host side).

A converted model is a folder with `params.safetensors` (flat "visual.blocks.qkv_w"-style keys,
float32, the config also stored in the file's metadata), `config.json`, and tokenizer files: the
source's when it had any, else a copy of open_clip's vocabulary file when that is installed.
"""

from __future__ import annotations

import json
import os
import shutil
import warnings

import numpy as np

from rzjax import atomic
from rzjax.clip.config import CLIPConfig
from rzjax.clip.tokenizer import (
    BPE_GZ_NAME,
    TOKENIZER_FILES,
    find_bpe_gz,
    missing_tokenizer_message,
)

PARAMS_FILE = "params.safetensors"
CONFIG_FILE = "config.json"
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


def read_safetensors(path: str) -> dict[str, np.ndarray]:
    """Tensors of a .safetensors file; an empty, corrupt or truncated file gets a clear error."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    if not os.path.isfile(path):
        raise FileNotFoundError(f"checkpoint file not found: {path}")
    if os.path.getsize(path) == 0:
        raise ValueError(f"{path} is empty (0 bytes): the download or copy did not finish; "
                         "delete it and download or copy it again")
    try:
        return load_file(path)
    except SafetensorError as e:
        raise ValueError(f"{path} is corrupt or truncated, not a readable safetensors file "
                         f"({e}); delete it and download or re-export it") from e
    except Exception as e:  # a dtype numpy cannot hold (e.g. float8): go through torch
        try:
            from safetensors.torch import load_file as load_torch
        except ImportError:
            raise ValueError(f"{path}: numpy cannot read its tensors ({e}); install torch "
                             "(CPU build is enough) to read it") from e
        return {k: v.float().numpy() for k, v in load_torch(path).items()}


def _read_pickle(path: str) -> dict[str, np.ndarray]:
    try:
        import torch
    except ImportError as e:
        raise ImportError(f"reading {path} needs torch installed (CPU build is enough), or "
                          "convert a .safetensors copy of it instead") from e
    if os.path.getsize(path) == 0:
        raise ValueError(f"{path} is empty (0 bytes): download or copy it again")
    try:
        sd = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises many types (UnpicklingError, RuntimeError, EOFError)
        raise ValueError(f"{path} is corrupt or not a PyTorch state dict "
                         f"({type(e).__name__}: {e}); download or re-export it") from e
    if isinstance(sd, dict) and "state_dict" in sd:
        sd = sd["state_dict"]
    if not isinstance(sd, dict):
        raise ValueError(f"{path} holds a {type(sd).__name__}, not a state dict of tensors")
    return {k: v.float().numpy() if v.is_floating_point() else v.numpy() for k, v in sd.items()}


class PickleRefusedError(ValueError):
    """A PyTorch pickle that only ``allow_pickle=True`` reads (it can run code); ``path``."""

    def __init__(self, path: str, message: str):
        super().__init__(message)
        self.path = path


def read_state_dict(path: str, *, allow_pickle: bool = False) -> dict[str, np.ndarray]:
    """Tensors of a .safetensors file, or of a PyTorch .bin/.pt when `allow_pickle` is set."""
    if not os.path.isfile(path):
        raise FileNotFoundError(f"checkpoint file not found: {path}")
    if path.endswith(".safetensors"):
        return read_safetensors(path)
    if path.endswith((".bin", ".pt", ".pth")):
        if not allow_pickle:
            raise PickleRefusedError(
                path, f"{path} is a pickle (PyTorch) file, which can run code when loaded; pass "
                "allow_pickle=True if you trust it, or use .safetensors")
        return _read_pickle(path)
    raise ValueError(f"unsupported checkpoint type {path!r}: expected .safetensors or .bin")


def check_finite(tensors: dict, what: str) -> None:
    """Raise ValueError naming the first float tensor of `tensors` that holds NaN or inf."""
    for key in sorted(tensors):
        v = np.asarray(tensors[key])
        if v.dtype.kind in "iub":  # integer buffers (e.g. position ids) cannot be non-finite
            continue
        v = v.astype(np.float32, copy=False)  # also covers ml_dtypes' bfloat16 (kind "V")
        if not np.isfinite(v).all():
            nan = int(np.isnan(v).sum())
            inf = int(np.isinf(v).sum())
            raise ValueError(
                f"{what}: tensor {key!r} holds {nan} NaN and {inf} inf values; the checkpoint "
                "is damaged or was saved after a diverged run: download or re-export it"
            )


def _is_float(dtype: np.dtype) -> bool:
    return dtype.kind == "f" or dtype.name == "bfloat16"  # ml_dtypes' bfloat16 has kind "V"


def check_dtypes(tensors: dict, what: str, *, exact: np.dtype | None = None) -> None:
    """Raise ValueError naming the first tensor of `tensors` that is not a float tensor (or not
    of dtype `exact`): bool or int weights of the right shapes would load as garbage."""
    for key in sorted(tensors):
        dtype = np.asarray(tensors[key]).dtype
        if (exact is not None and dtype != exact) or not _is_float(dtype):
            want = np.dtype(exact).name if exact is not None else "floating-point"
            raise ValueError(f"{what}: tensor {key!r} has dtype {dtype.name}, weights must be "
                             f"{want}; the file is damaged or not a CLIP checkpoint: download "
                             "or re-export it")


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


class MissingTokenizerWarning(UserWarning):
    """A converted folder has no tokenizer files and no bundled vocabulary is installed."""


def tokenizer_source(directory: str) -> str | None:
    """The tokenizer file(s) `Tokenizer.from_dir(directory)` would read there, or None."""
    if os.path.isfile(os.path.join(directory, "tokenizer.json")):
        return "tokenizer.json"
    if all(os.path.isfile(os.path.join(directory, n)) for n in ("vocab.json", "merges.txt")):
        return "vocab.json + merges.txt"
    if os.path.isfile(os.path.join(directory, BPE_GZ_NAME)):
        return BPE_GZ_NAME
    return None


def _copy(src: str, dst: str) -> None:
    with atomic.atomic_path(dst) as tmp:
        shutil.copyfile(src, tmp)


def _write_tokenizer(out_dir: str, tokenizer_dir: str | None) -> str | None:
    """Copy the source's tokenizer files, else open_clip's vocabulary; returns what was used."""
    if tokenizer_dir:
        for name in TOKENIZER_FILES:
            src, dst = os.path.join(tokenizer_dir, name), os.path.join(out_dir, name)
            if os.path.exists(src) and os.path.abspath(src) != os.path.abspath(dst):
                _copy(src, dst)
    if tokenizer_source(out_dir) is None:
        # Copy the vocabulary in, so the folder loads on an install without open-clip-torch.
        bundled = find_bpe_gz()
        if bundled is not None:
            _copy(bundled, os.path.join(out_dir, BPE_GZ_NAME))
    return tokenizer_source(out_dir)


def save_converted(out_dir: str, params: dict, config: CLIPConfig, *, source: dict | None = None,
                   tokenizer_dir: str | None = None) -> str:
    """Write params.safetensors + config.json + tokenizer files into `out_dir`; returns it.

    Tokenizer files come from `tokenizer_dir`, else open_clip's vocabulary file when installed;
    with neither, a `MissingTokenizerWarning` says the folder will not load on a base install.
    """
    from safetensors.numpy import save_file

    flat = {k: np.array(v, np.float32, order="C") for k, v in flatten(params).items()}
    check_finite(flat, f"converted parameters for {out_dir}")
    os.makedirs(out_dir, exist_ok=True)
    tokenizer = _write_tokenizer(out_dir, tokenizer_dir)
    meta = {"config": config.to_dict(), "source": source or {}, "format": "rzjax-clip-v1",
            "tokenizer": tokenizer}
    with atomic.atomic_path(os.path.join(out_dir, PARAMS_FILE)) as tmp:
        save_file(flat, tmp, metadata={"rzjax": json.dumps(meta)})
    atomic.write_json(os.path.join(out_dir, CONFIG_FILE), meta)
    if tokenizer is None:
        warnings.warn(missing_tokenizer_message(out_dir), MissingTokenizerWarning, stacklevel=2)
    return out_dir


def is_converted(directory: str) -> bool:
    """True when `directory` holds a converted rzjax model."""
    return all(os.path.isfile(os.path.join(directory, f)) for f in (PARAMS_FILE, CONFIG_FILE))


def load_converted(directory: str) -> tuple[dict, CLIPConfig, dict]:
    """(params as numpy float32, config, metadata) of a converted folder; checks every key."""
    from rzjax.clip.model import param_shapes

    if not is_converted(directory):
        raise FileNotFoundError(f"no converted rzjax CLIP model in {directory} "
                                f"(expected {PARAMS_FILE} and {CONFIG_FILE})")
    config_path = os.path.join(directory, CONFIG_FILE)
    try:
        with open(config_path) as f:
            meta = json.load(f)
        config = CLIPConfig.from_dict(meta["config"])
    except (ValueError, KeyError, TypeError, AttributeError) as e:  # JSON or CLIPConfig errors
        raise ValueError(f"{config_path} is corrupt or impossible ({' '.join(str(e).split())}); "
                         "convert the checkpoint again with python -m rzjax.clip.convert") from e
    params_path = os.path.join(directory, PARAMS_FILE)
    flat = read_safetensors(params_path)
    check_dtypes(flat, params_path, exact=np.dtype(np.float32))
    want = flatten(param_shapes(config))
    missing, extra = sorted(set(want) - set(flat)), sorted(set(flat) - set(want))
    if missing or extra:
        raise ValueError(f"{directory}: converted file does not match {config.name}: "
                         f"missing {missing[:10]}, unexpected {extra[:10]}")
    for k, shape in want.items():
        if tuple(flat[k].shape) != tuple(shape):
            raise ValueError(f"{directory}: {k} has shape {list(flat[k].shape)}, "
                             f"expected {list(shape)}")
    check_finite(flat, directory)
    return unflatten(flat), config, meta
