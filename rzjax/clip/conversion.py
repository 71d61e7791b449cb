"""Convert a CLIP checkpoint to an rzjax folder (host side); the command line is
``rzjax.clip.convert``.

``convert(src, out)`` reads a .safetensors file (OpenAI/open_clip or transformers CLIPModel
names), a PyTorch .bin (only with ``allow_pickle=True``), a folder holding one of those (e.g. a
``save_pretrained`` folder), or ``hf://owner/repo`` (downloaded through huggingface_hub;
``filename``, ``revision``).
"""

from __future__ import annotations

import os

from rzjax.clip.checkpoint import IGNORED_KEYS, detect_format, infer_config, state_dict_to_params
from rzjax.clip.io import (
    TOKENIZER_FILES,
    WEIGHT_FILES,
    PickleRefusedError,
    check_dtypes,
    check_finite,
    read_state_dict,
    save_converted,
    source_hints,
)

HF_PREFIX = "hf://"


def _resolve_local(src: str, allow_pickle: bool) -> str:
    if os.path.isfile(src):
        return src
    if os.path.isdir(src):
        for name in WEIGHT_FILES:
            path = os.path.join(src, name)
            if os.path.isfile(path) and (path.endswith(".safetensors") or allow_pickle):
                return path
        pickles = [n for n in WEIGHT_FILES if n.endswith(".bin")
                   and os.path.isfile(os.path.join(src, n))]
        if pickles:
            raise PickleRefusedError(
                os.path.join(src, pickles[0]), f"no .safetensors CLIP weights in {src}; "
                f"{pickles} present, a pickle (PyTorch) file that can run code when loaded: "
                "pass allow_pickle=True if you trust it")
        raise FileNotFoundError(f"no CLIP weight file in {src}; looked for {WEIGHT_FILES}")
    raise FileNotFoundError(f"checkpoint not found: {src}")


HUB_TIMEOUT_S = 5.0  # the one probe request: an unreachable hub fails in seconds, not minutes
_OFFLINE_VARS = ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE")


class HubUnavailableError(OSError):
    """The hub cannot give a file (offline, unreachable, or it refused); ``reason`` says why."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


class DownloadFailedError(OSError):
    """``convert("hf://...")`` could not download the weights; the fields say which and why."""

    def __init__(self, repo_id: str, filename: str, revision: str, reason: str):
        super().__init__(f"downloading {filename} from huggingface.co/{repo_id} (revision "
                         f"{revision}) failed: {reason}; check the repo, filename=, revision= "
                         "and the network")
        # ``file``, not ``filename``: OSError prints a set ``filename`` instead of the message
        self.repo_id, self.file, self.revision, self.reason = repo_id, filename, revision, reason


def hub_offline() -> bool:
    """Whether ``HF_HUB_OFFLINE`` (or ``TRANSFORMERS_OFFLINE``) is set, read now."""
    return any(os.environ.get(v, "").strip().lower() in ("1", "true", "yes", "on")
               for v in _OFFLINE_VARS)


def hub_unreachable(repo_id: str, filename: str, revision: str | None = None) -> str | None:
    """None if one HEAD request for the file (no retries, ``HUB_TIMEOUT_S``) is answered,
    else why not, in one line."""
    from huggingface_hub import get_hf_file_metadata, hf_hub_url

    try:
        get_hf_file_metadata(hf_hub_url(repo_id, filename, revision=revision),
                             timeout=HUB_TIMEOUT_S)
    except Exception as e:  # hub errors are many types (DNS, HTTP, gated, not found)
        return f"{type(e).__name__}: {e}"
    return None


def download(repo_id: str, filename: str, revision: str | None = None) -> str:
    """Fetch `filename` and any side files (configs, tokenizer) of `repo_id`; returns its path.

    The hub cache comes first. Otherwise, unless HF_HUB_OFFLINE is set, one probe request
    (``hub_unreachable``) decides whether to download at all: huggingface_hub's own download
    retries an unreachable hub for ~25 s. ``HubUnavailableError`` says why it failed.
    """
    from huggingface_hub import hf_hub_download

    try:
        path = hf_hub_download(repo_id, filename, revision=revision, local_files_only=True)
        cached = True
    except Exception:  # not in the hub cache
        cached = False
        if hub_offline():
            raise HubUnavailableError("HF_HUB_OFFLINE is set and the hub cache does not hold "
                                      "it") from None
        reason = hub_unreachable(repo_id, filename, revision)
        if reason is not None:
            raise HubUnavailableError(reason) from None
        try:
            path = hf_hub_download(repo_id, filename, revision=revision)
        except Exception as e:
            raise HubUnavailableError(f"{type(e).__name__}: {e}") from e
    for side in ("config.json", "open_clip_config.json", *TOKENIZER_FILES[:3]):
        try:  # with the weights cached, only cached side files (no retries against the hub)
            hf_hub_download(repo_id, side, revision=revision, local_files_only=cached)
        except Exception:  # side files are optional; the bundled vocabulary is the fallback
            continue
    return path


def convert(src: str, out: str, *, name: str | None = None, activation: str | None = None,
            allow_pickle: bool = False, filename: str | None = None,
            revision: str | None = None) -> str:
    """Convert `src` (file, folder or hf://repo) into the rzjax folder `out`; returns `out`."""
    source = {"src": src}
    if src.startswith(HF_PREFIX):
        repo_id = src[len(HF_PREFIX):]
        filename = filename or WEIGHT_FILES[0]
        try:
            path = download(repo_id, filename, revision)
        except HubUnavailableError as e:
            raise DownloadFailedError(repo_id, filename, revision or "main", e.reason) from e
        source.update(repo_id=repo_id, filename=filename, revision=revision or "main")
    else:
        path = _resolve_local(src, allow_pickle)
    side_dir = os.path.dirname(os.path.abspath(path))
    sd = read_state_dict(path, allow_pickle=allow_pickle)
    fmt = detect_format(sd)
    # Ignored buffers may hold -inf by design (OpenAI's causal attn_mask).
    weights = {k: v for k, v in sd.items() if k not in IGNORED_KEYS}
    check_dtypes(weights, path)
    check_finite(weights, path)
    hints = source_hints(side_dir)
    if activation:
        hints["activation"] = activation
    config = infer_config(sd, fmt, name=name, **hints)
    params = state_dict_to_params(sd, config, fmt)
    source.update(file=os.path.basename(path), format=fmt)
    return save_converted(out, params, config, source=source, tokenizer_dir=side_dir)
