"""Errors whose message is meant for the user: it names the problem and the fix.

Library code raises ``UserError`` with Python's spelling of the fix (``overwrite=True``,
``out_dir``); the command lines (``rzjax.cli``) print it in one line, spelled with their own
flags, and raise ``UsageError`` for a bad flag value.
"""

from __future__ import annotations

__all__ = ["UsageError", "UserError"]


class UserError(Exception):
    """An error whose message is meant for the user (names the problem and the fix)."""


class UsageError(UserError):
    """A bad command-line value: printed like a bad flag (``PROG: error: ... (see --help)``),
    exit code 2. Raised by command lines only; the library speaks Python (``UserError``)."""
