"""Where rzjax keeps what it can rebuild, and JAX's persistent compilation cache.

The cache root is ``$RZJAX_CACHE_DIR``, else ``~/.cache/rzjax`` (read at call time): converted
CLIP weights in ``clip/``, robot models built from example-robot-data in ``robots/``.

JAX's persistent compilation cache is off by default in every rzjax command line, as in JAX
itself: a compiled training graph (renderer, CLIP and PPO in one program) is large, so nothing
is written to disk unasked, and one switch works everywhere: ``JAX_COMPILATION_CACHE_DIR``,
which JAX reads itself in the Python API, notebooks and every command line. A command line's
``--compilation-cache DIR`` turns it on for one run; the minimum compile time worth caching is
JAX's (``JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS``, 1 s unless set).
"""

from __future__ import annotations

import os
from collections.abc import Mapping

__all__ = ["CACHE_ENV", "COMPILATION_CACHE_ENV", "cache_root", "compilation_cache_dir",
           "configure_compilation_cache"]

CACHE_ENV = "RZJAX_CACHE_DIR"
COMPILATION_CACHE_ENV = "JAX_COMPILATION_CACHE_DIR"  # JAX's own variable


def cache_root(*parts: str, env: Mapping[str, str] | None = None) -> str:
    """``$RZJAX_CACHE_DIR/<parts>``, else ``~/.cache/rzjax/<parts>`` (`env`: os.environ)."""
    env = os.environ if env is None else env
    root = env.get(CACHE_ENV) or os.path.join(os.path.expanduser("~"), ".cache", "rzjax")
    return os.path.join(root, *parts)


def compilation_cache_dir(flag: str | None, env: Mapping[str, str] | None = None,
                          *, enabled: bool = True) -> str | None:
    """Where compiled programs go: `flag` (``--compilation-cache DIR``), else
    ``$JAX_COMPILATION_CACHE_DIR``; None: not cached (also when not `enabled`)."""
    env = os.environ if env is None else env
    if not enabled:
        return None
    return flag or env.get(COMPILATION_CACHE_ENV) or None


def configure_compilation_cache(flag: str | None, *, enabled: bool = True) -> str | None:
    """Point JAX's persistent compilation cache at ``compilation_cache_dir(flag)`` (`enabled`
    False: off, even with ``$JAX_COMPILATION_CACHE_DIR`` set); returns that folder or None.
    Call before the first compile."""
    import jax

    path = compilation_cache_dir(flag, enabled=enabled)
    if not enabled:
        jax.config.update("jax_enable_compilation_cache", False)
    elif flag:
        jax.config.update("jax_compilation_cache_dir", flag)
    return path
