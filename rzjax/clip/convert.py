"""Convert a CLIP checkpoint to an rzjax folder: the command line on ``rzjax.clip.conversion``.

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
from rzjax.clip.config import describe
from rzjax.clip.conversion import DownloadFailedError, convert
from rzjax.clip.io import MissingTokenizerWarning, PickleRefusedError, load_converted
from rzjax.errors import UsageError, UserError

PROG = "python -m rzjax.clip.convert"


def build_parser() -> OneLineParser:
    """The argument parser."""
    ap = OneLineParser(prog=PROG, description=__doc__,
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
    return ap


def main(argv=None) -> int:
    """``python -m rzjax.clip.convert``; user errors end in one line (``rzjax.cli``)."""
    return run_main(_main, argv, prog=PROG)


def _main(argv) -> int:
    args = build_parser().parse_args(argv)
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise UsageError(f"--out {args.out} is a file; pass a folder path")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MissingTokenizerWarning)
        try:
            out = convert(args.src, args.out, name=args.name, activation=args.activation,
                          allow_pickle=args.allow_pickle, filename=args.filename,
                          revision=args.revision)
        except PickleRefusedError as e:
            raise UsageError(f"{e.path} is a pickle (PyTorch) file, which can run code when "
                             "loaded; pass --allow-pickle if you trust it, or use .safetensors"
                             ) from e
        except DownloadFailedError as e:
            raise UserError(f"downloading {e.file} from huggingface.co/{e.repo_id} "
                            f"(revision {e.revision}) failed: {e.reason}; check the repo, "
                            "--filename, --revision and the network") from e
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
