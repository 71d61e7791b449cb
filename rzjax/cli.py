"""What every rzjax command line shares: one-line errors, tracebacks only on request.

    from rzjax.cli import OneLineParser, run_main

    def _main(argv) -> int:
        args = OneLineParser(prog=PROG, description=...).parse_args(argv)
        ...

    def main(argv=None) -> int:
        return run_main(_main, argv, prog=PROG)

One convention for every command line: a bad flag, or a flag value the command's own checks
refuse (``rzjax.errors.UsageError``), is one line ``PROG: error: MESSAGE (see --help)`` and exit
code 2 (``OneLineParser``, which also adds ``--debug``). ``run_main`` turns the other exceptions
a user can cause and fix (bad values, missing or unreadable files, missing optional packages,
``rzjax.errors.UserError``) into one line ``error: MESSAGE`` and exit code 1; anything else is
a bug and keeps its traceback. ``--debug`` on the command line or
``RZJAX_DEBUG=1`` re-raises everything as is. This module imports nothing heavy, so every
command line can use it before importing jax.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence

from rzjax import noise, quiet_imports, xla_cpu
from rzjax.errors import UsageError, UserError
from rzjax.noise import DEBUG_ENV

DEBUG_FLAG = "--debug"
EXIT_ERROR = 1
EXIT_USAGE = 2  # argparse's code for a bad flag
EXIT_INTERRUPTED = 130  # 128 + SIGINT, what shells report for Ctrl-C

# What a user can cause and fix; everything else is a bug and keeps its traceback.
USER_ERRORS: tuple[type[BaseException], ...] = (UserError, ValueError, OSError, ImportError)

__all__ = ["DEBUG_ENV", "USER_ERRORS", "HelpFormatter", "OneLineParser", "debug_enabled",
           "one_line", "run_main", "usage_line"]


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` with every default: a flag's ``default_text`` attribute (set where the
    default lives in a config dataclass and the flag defaults to "not given"), else the
    parser's own default; switches and empty defaults get no suffix."""

    def _get_help_string(self, action):
        text = action.help or ""
        shown = getattr(action, "default_text", None)
        if shown is not None:
            return f"{text} (default: {shown})"
        d = action.default
        # identity, not ==: a default of 0 is shown (0 == False)
        if d is None or d is False or d is argparse.SUPPRESS or d == [] or "%(default)" in text:
            return text
        return super()._get_help_string(action)


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser with ``--debug`` whose errors are one line (no usage block), exit 2,
    and whose ``--help`` shows every default (``HelpFormatter``)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)
        self.add_argument(DEBUG_FLAG, action="store_true",
                          help=f"show full tracebacks on errors (or set {DEBUG_ENV}=1)")

    def error(self, message: str):
        """Print ``prog: error: message (see --help)`` and exit 2."""
        self.exit(EXIT_USAGE, usage_line(self.prog, message))


def usage_line(prog: str, message: str) -> str:
    """How every rzjax command line reports bad usage (argparse's and its own checks')."""
    return f"{prog}: error: {message} (see --help)\n"


def debug_enabled(argv: Sequence[str] | None = None) -> bool:
    """True with `--debug` in `argv` (default sys.argv[1:]) or RZJAX_DEBUG=1/true/yes in env."""
    args = sys.argv[1:] if argv is None else argv
    return DEBUG_FLAG in args or noise.debug_env()


def one_line(exc: BaseException) -> str:
    """The exception's message on one line (a bare OSError or KeyError gets its type name)."""
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        msg = f"{exc.strerror}: {exc.filename}"
    elif isinstance(exc, KeyError) and exc.args:
        msg = str(exc.args[0])
    else:
        msg = str(exc)
    msg = " ".join(part.strip() for part in msg.splitlines() if part.strip())
    return msg or type(exc).__name__


def run_main(main: Callable[[list[str] | None], int | None], argv: Sequence[str] | None = None,
             *, prog: str | None = None, debug: bool | None = None,
             errors: tuple[type[BaseException], ...] = USER_ERRORS,
             on_interrupt: Callable[[], str] | None = None) -> int:
    """Call `main(argv)`; the exit code (0, 1, 2, 130).

    A ``UsageError`` prints ``usage_line(prog, msg)`` (`prog` defaults to the script's name, as
    argparse's does) and returns 2; the other `errors` print ``error: <msg>`` and return 1.

    Before `main` runs, mujoco.mjx's optional-backend notices are filtered out of stdout
    (`rzjax.quiet_imports`) and the fast XLA:CPU settings are set (`rzjax.xla_cpu`).
    `debug` (default: `debug_enabled(argv)`) re-raises instead, and shows the library's
    contained noise (`rzjax.noise.shown`).
    Ctrl-C prints `interrupted` or `interrupted: <on_interrupt()>` (e.g. where the last
    checkpoint is) and returns 130. argparse's own usage errors (SystemExit 2) pass through.
    """
    quiet_imports.install()  # mujoco.mjx's "Failed to import warp" lines read as our errors
    xla_cpu.configure()  # before JAX starts: MJX on a CPU ~250x faster (rzjax.xla_cpu)
    argv = None if argv is None else list(argv)
    if debug is None:
        debug = debug_enabled(argv)
    try:
        with noise.shown(debug):
            code = main(argv)
    except KeyboardInterrupt:
        if debug:
            raise
        detail = on_interrupt() if on_interrupt is not None else ""
        print(f"interrupted{': ' + detail if detail else ''}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except UsageError as e:
        if debug:
            raise
        name = prog or os.path.basename(sys.argv[0])
        print(usage_line(name, one_line(e)), end="", file=sys.stderr)
        return EXIT_USAGE
    except errors as e:
        if debug:
            raise
        print(f"error: {one_line(e)}", file=sys.stderr)
        return EXIT_ERROR
    return 0 if code is None else int(code)
