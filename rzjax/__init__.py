"""Reward-Zero in JAX/MJX (see README.md). Importing it has no side effects.

``rzjax.load_policy(run_dir)`` (``rzjax.policy``) is imported on first use, so ``import rzjax``
stays free of JAX and Brax.
"""

from typing import Any

__all__ = ["load_policy"]


def __getattr__(name: str) -> Any:
    """``rzjax.load_policy``, imported when first asked for (PEP 562)."""
    if name == "load_policy":
        from rzjax.policy import load_policy

        return load_policy
    raise AttributeError(f"module 'rzjax' has no attribute {name!r}")
