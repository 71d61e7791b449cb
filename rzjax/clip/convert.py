"""Convert a CLIP checkpoint to an rzjax folder (host side).

    python -m rzjax.clip.convert SRC --out DST [--name ViT-B-32] [--activation quick_gelu]

SRC is a .safetensors file (OpenAI/open_clip or transformers CLIPModel names), a PyTorch .bin
(only with --allow-pickle), a folder holding one of those (e.g. a `save_pretrained` folder), or
`hf://owner/repo` (downloaded through huggingface_hub; --filename, --revision).
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings

from rzjax.cli import OneLineParser, run_main
from rzjax.clip.checkpoint import IGNORED_KEYS, detect_format, infer_config, state_dict_to_params
from rzjax.clip.config import describe
from rzjax.clip.io import (
    TOKENIZER_FILES,
    WEIGHT_FILES,
    MissingTokenizerWarning,
    check_dtypes,
    check_finite,
    load_converted,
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
        hint = f" ({pickles} present: pass --allow-pickle to read it)" if pickles else ""
        raise FileNotFoundError(f"no CLIP weight file in {src}; looked for {WEIGHT_FILES}{hint}")
    raise FileNotFoundError(f"checkpoint not found: {src}")


HUB_TIMEOUT_S = 5.0  # the one probe request: an unreachable hub fails in seconds, not minutes
_OFFLINE_VARS = ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE")


class HubUnavailableError(OSError):
    """The hub cannot give a file (offline, unreachable, or it refused); ``reason`` says why."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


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
            raise OSError(f"downloading {filename} from huggingface.co/{repo_id} (revision "
                          f"{revision or 'main'}) failed: {e.reason}; check the repo, "
                          "--filename, --revision and the network") from e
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


def main(argv=None) -> int:
    """``python -m rzjax.clip.convert``; user errors end in one line (exit 1), see rzjax.cli."""
    return run_main(_main, argv)


def _main(argv) -> int:
    ap = OneLineParser(prog="python -m rzjax.clip.convert", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src", help="checkpoint file, folder, or hf://owner/repo")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--name", help="architecture name to check against (e.g. ViT-B-32)")
    ap.add_argument("--activation", choices=("quick_gelu", "gelu"),
                    help="override the MLP activation (OpenAI weights: quick_gelu; LAION: gelu)")
    ap.add_argument("--allow-pickle", action="store_true",
                    help="allow reading PyTorch .bin pickles (needs torch; only trusted files)")
    ap.add_argument("--filename", help="weight file inside an hf:// repo")
    ap.add_argument("--revision", help="revision of an hf:// repo (branch, tag, refs/pr/N)")
    args = ap.parse_args(argv)
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise ValueError(f"--out {args.out} is a file; pass a folder path")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MissingTokenizerWarning)
        out = convert(args.src, args.out, name=args.name, activation=args.activation,
                      allow_pickle=args.allow_pickle, filename=args.filename,
                      revision=args.revision)
    for w in caught:  # one line each, not Python's two-line "file:line: Warning" format
        if issubclass(w.category, MissingTokenizerWarning):
            print(f"warning: {w.message}", file=sys.stderr)
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    _, config, meta = load_converted(out)
    tok = meta.get("tokenizer")
    how = f"tokenizer: {tok}" if tok else "NO tokenizer files: see the warning above"
    print(f"converted {args.src} ({meta['source']['format']} names) -> {out}: "
          f"{describe(config)}; {how}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
