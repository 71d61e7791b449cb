"""Errors whose message is meant for the user: it names the problem and the fix.

Library code raises them with Python's spelling of the fix (``overwrite=True``, ``out_dir``);
the command lines (``rzjax.cli``) print them in one line, spelled with their own flags.
"""

from __future__ import annotations

__all__ = ["UserError"]


class UserError(Exception):
    """An error whose message is meant for the user (names the problem and the fix)."""
