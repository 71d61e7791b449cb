"""Value checks of CLIP inputs (frame range, token ids), run only on concrete arrays.

A check on values needs the values, so these run eagerly on NumPy arrays and on jax arrays
outside a trace, and are skipped under `jit` / `vmap` / `grad` (tracers): inside a compiled
graph a float frame in [0, 255] or an out-of-vocabulary id cannot raise. Validate on the host
first (`check_frames` / `check_tokens`) when inputs come from outside the graph.
"""

from __future__ import annotations

import jax
import numpy as np

_Tracer = getattr(jax.core, "Tracer", ())  # `isinstance(x, ())` is False: never skip


def is_concrete(x) -> bool:
    """True when `x`'s values are available now (not a tracer inside jit/vmap/grad)."""
    return not isinstance(x, _Tracer)


def _min_max(x) -> tuple[float, float]:
    if isinstance(x, np.ndarray):
        return float(np.min(x)), float(np.max(x))
    import jax.numpy as jnp

    lo, hi = jax.device_get((jnp.min(x), jnp.max(x)))  # one transfer for both
    return float(lo), float(hi)


def check_batch(n: int, what: str, fn: str) -> None:
    """Raise ValueError for an empty batch (0 frames / 0 texts)."""
    if n == 0:
        raise ValueError(f"{fn} got an empty batch (0 {what}); pass at least one")


def check_frames(frames) -> None:
    """Float frames must lie in [0, 1] (finite); uint8 frames are always valid.

    Skipped for tracers. Float frames in [0, 255] were once read as 255x too bright.
    """
    if not is_concrete(frames):
        return
    import jax.numpy as jnp

    # jnp.issubdtype also knows bfloat16 as a float.
    if not jnp.issubdtype(frames.dtype, jnp.floating) or frames.size == 0:
        return
    lo, hi = _min_max(frames)
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise ValueError("float frames hold NaN or inf values; pass finite frames in [0, 1] "
                         "or uint8 frames in [0, 255]")
    if lo < 0.0 or hi > 1.0:
        hint = " (looks like 0..255: divide by 255 or pass uint8)" if hi > 1.0 else ""
        raise ValueError(f"float frames must lie in [0, 1], got values in [{lo:g}, {hi:g}]"
                         f"{hint}; or pass uint8 frames in [0, 255]")


def check_tokens(tokens, vocab_size: int) -> None:
    """Token ids must lie in [0, vocab_size); skipped for tracers."""
    if not is_concrete(tokens) or tokens.size == 0:
        return
    lo, hi = _min_max(tokens)
    if lo < 0 or hi >= vocab_size:
        raise ValueError(f"token ids must lie in [0, {vocab_size}) (the model's vocabulary "
                         f"size), got ids in [{int(lo)}, {int(hi)}]; tokenize with the model's "
                         "own tokenizer (LoadedCLIP.tokenizer)")
