"""Helpers shared by the benchmark scripts (run as ``python bench/<script>.py``)."""

from __future__ import annotations

import time


def time_calls(fn, min_time: float, sync):
    """(seconds per call, calls): warm up, then time enough calls to fill `min_time`."""
    sync(fn())
    sync(fn())
    t = time.perf_counter()
    sync(fn())
    one = max(time.perf_counter() - t, 1e-6)
    n = int(min(max(min_time / one, 3), 500))
    t = time.perf_counter()
    out = None
    for _ in range(n):
        out = fn()
    sync(out)
    return (time.perf_counter() - t) / n, n


def roofline(jax, jnp, n: int, dtype, min_time: float) -> float:
    """Measured TFLOP/s of one big square matmul in `dtype` (fp32 at highest precision)."""
    prec = jax.lax.Precision.HIGHEST if dtype == jnp.float32 else None
    a = jax.random.normal(jax.random.PRNGKey(0), (n, n), dtype)
    b = jax.random.normal(jax.random.PRNGKey(1), (n, n), dtype)
    f = jax.jit(lambda x, y: jnp.dot(x, y, precision=prec))
    sec, _ = time_calls(lambda: f(a, b), min_time, lambda x: x.block_until_ready())
    return 2 * n**3 / sec / 1e12


def parse_variants(text: str) -> list[tuple[str, dict]]:
    """'base;ls_iterations=4,cone=elliptic' -> [('base', {}), ('ls_iterations=4,...', {...})]."""
    import ast

    out = []
    for item in (v.strip() for v in text.split(";")):
        if not item:
            continue
        overrides = {}
        if item != "base":
            for kv in item.split(","):
                if "=" not in kv:
                    raise ValueError(f"variant {item!r}: expected k=v pairs, got {kv!r}")
                k, v = (x.strip() for x in kv.split("=", 1))
                try:
                    overrides[k] = ast.literal_eval(v)
                except (ValueError, SyntaxError):
                    overrides[k] = v  # bare strings such as cone=pyramidal
        out.append((item, overrides))
    return out
