"""Contain orbax's noise around a checkpoint save or load whose failure rzjax reports itself.

A checkpoint that fails to load (half-written data files) or to save (a full disk) makes orbax
and tensorstore print pages: absl ERROR records with tracebacks from orbax's worker threads,
asyncio's "Task exception was never retrieved", and "RuntimeError: Event loop is closed"
tracebacks that tensorstore's threads print through ``sys.stderr`` when they call back into a
loop orbax already closed. The caller catches the exception and says in one line what happened
and what was kept, so inside ``contained()`` the ``absl``, ``asyncio``, ``orbax`` and
``tensorstore`` loggers keep records below CRITICAL to themselves, and what reaches
``sys.stderr`` or ``sys.unraisablehook`` is held (the yielded list), not printed. Output that
C++ code writes to file descriptor 2 itself is not Python's to hold.

``shown()`` turns the containment off for the code it wraps (the command lines wrap
everything in it under ``--debug``, ``rzjax.cli.run_main``); so does ``RZJAX_DEBUG=1`` in the
environment. The library never reads the command line itself.
"""

from __future__ import annotations

import contextlib
import contextvars
import io
import logging
import os
import sys
import time
from collections.abc import Iterator

NOISY_LOGGERS = ("absl", "asyncio", "orbax", "tensorstore")
GRACE_S = 0.5  # how long a failed block keeps holding stderr for late callbacks
DEBUG_ENV = "RZJAX_DEBUG"  # set to 1/true/yes/on: show everything (as --debug does)

__all__ = ["DEBUG_ENV", "contained", "debug_env", "shown"]

_SHOWN = contextvars.ContextVar("rzjax_noise_shown", default=False)


def debug_env() -> bool:
    """Whether ``RZJAX_DEBUG`` asks for everything to be shown (1, true, yes or on)."""
    return os.environ.get(DEBUG_ENV, "").strip().lower() in ("1", "true", "yes", "on")


@contextlib.contextmanager
def shown(on: bool = True) -> Iterator[None]:
    """Inside, ``contained()`` holds nothing back when ``on`` (a command line's ``--debug``)."""
    token = _SHOWN.set(on)
    try:
        yield
    finally:
        _SHOWN.reset(token)


@contextlib.contextmanager
def contained() -> Iterator[list[str]]:
    """Hold orbax's logs and stray tracebacks while the block runs; yields the held lines."""
    held: list[str] = []
    if _SHOWN.get() or debug_env():
        yield held
        return
    loggers = [logging.getLogger(name) for name in NOISY_LOGGERS]
    levels = [lg.level for lg in loggers]
    buf = io.StringIO()
    old_hook = sys.unraisablehook

    def hold_unraisable(info) -> None:
        held.append(f"{type(info.exc_value).__name__}: {info.exc_value}")

    try:
        for lg in loggers:
            lg.setLevel(logging.CRITICAL)
        sys.unraisablehook = hold_unraisable
        with contextlib.redirect_stderr(buf):
            try:
                yield held
            except BaseException:
                # tensorstore's threads still call back into the loop orbax closed, and print
                # "Event loop is closed" tracebacks shortly after the failure: wait for them
                time.sleep(GRACE_S)
                raise
    finally:
        sys.unraisablehook = old_hook
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)
        held.extend(buf.getvalue().splitlines())
