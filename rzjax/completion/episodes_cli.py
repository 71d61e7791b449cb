"""Rebuild or check the stored paper episodes: the command line on ``episodes.regenerate``.

    python -m rzjax.completion.episodes_cli --regenerate          # roll out and rewrite the file
    python -m rzjax.completion.episodes_cli --check               # roll out, compare; 1 if changed
    python -m rzjax.completion.episodes_cli --regenerate --tasks push_cube

Errors end in one line (``rzjax.cli``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from rzjax.cli import OneLineParser, run_main
from rzjax.completion import episode_store as store
from rzjax.completion import paper
from rzjax.errors import UsageError

PROG = "python -m rzjax.completion.episodes_cli"


def build_parser() -> OneLineParser:
    """The argument parser."""
    p = OneLineParser(prog=PROG, description=__doc__,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--regenerate", action="store_true", help="roll out and write the file")
    mode.add_argument("--check", action="store_true", help="roll out and compare, write nothing")
    p.add_argument("--out", type=Path, default=None, help="file (default: the shipped one)")
    p.add_argument("--tasks", default=",".join(paper.TASK_ORDER), help="comma-separated tasks")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Rebuild (``--regenerate``) or compare (``--check``: exit 1 if changed) the stored paper
    episodes."""
    return run_main(_main, argv, prog=PROG)


def _main(argv: Sequence[str] | None) -> int:
    a = build_parser().parse_args(argv)
    tasks = [t.strip() for t in a.tasks.split(",") if t.strip()]
    unknown = sorted(set(tasks) - set(paper.TASK_ORDER))
    if unknown:
        raise UsageError(f"--tasks: {unknown} are not paper tasks; valid: "
                         f"{','.join(paper.TASK_ORDER)}")
    from rzjax.completion.episodes import regenerate  # jax and the tasks: after the flags

    entries = regenerate(a.out, tasks, write=a.regenerate, log=lambda s: print(s, flush=True))
    if not a.check:
        return 0
    path = Path(a.out or store.default_store_path())
    changed = [n for n, e in entries.items() if store.compare(path, n, e) != store.UNCHANGED]
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
