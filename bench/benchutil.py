"""Helpers shared by the benchmark scripts (run as ``python bench/<script>.py``)."""

from __future__ import annotations

import ast
import csv
import io
import json
import os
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


def parse_overrides(item: str) -> dict:
    """'ls_iterations=4,cone=elliptic' -> {'ls_iterations': 4, 'cone': 'elliptic'}."""
    if ";" in item:
        raise ValueError(f"overrides {item!r}: one set of k=v pairs only (no ';')")
    overrides = {}
    for kv in item.split(","):
        if "=" not in kv:
            raise ValueError(f"overrides {item!r}: expected k=v pairs, got {kv!r}")
        k, v = (x.strip() for x in kv.split("=", 1))
        try:
            overrides[k] = ast.literal_eval(v)
        except (ValueError, SyntaxError):
            overrides[k] = v  # bare strings such as cone=pyramidal
    return overrides


def parse_impls(text: str) -> list[str]:
    """'jax,warp' -> ['jax', 'warp']: physics backends (``TaskConfig.impl``), each once."""
    from rzjax.tasks.base import PHYSICS_IMPLS

    impls = [i.strip() for i in text.split(",") if i.strip()]
    bad = [i for i in impls if i not in PHYSICS_IMPLS]
    if bad or not impls or len(set(impls)) != len(impls):
        raise ValueError(f"--impl {text!r}: expected distinct names from "
                         f"{', '.join(PHYSICS_IMPLS)}, comma-separated")
    return impls


def add_impl_flag(ap, note: str = "") -> None:
    """``--impl IMPL,...`` on parser ``ap``: physics backends (default jax), parsed by
    ``parse_impls`` into a list; a bad list is argparse's one-line usage error."""
    import argparse

    def impls(text: str) -> list[str]:
        try:
            return parse_impls(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e).removeprefix("--impl ")) from None

    ap.add_argument("--impl", type=impls, default="jax", metavar="IMPL,...",
                    help=f"physics backends (TaskConfig.impl), e.g. jax,warp{note}")


def parse_variants(text: str) -> list[tuple[str, dict]]:
    """'base;ls_iterations=4,cone=elliptic' -> [('base', {}), ('ls_iterations=4,...', {...})]."""
    items = [v.strip() for v in text.split(";") if v.strip()]
    return [(item, {} if item == "base" else parse_overrides(item)) for item in items]


def write_results(out: str, fields: list[str], rows: list[dict], meta: dict) -> None:
    """Write ``rows`` to out/results.csv (columns ``fields``), ``meta`` + rows to results.json."""
    from rzjax import atomic

    os.makedirs(out, exist_ok=True)
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=fields)
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k, "") for k in fields})
    atomic.write_text(os.path.join(out, "results.csv"), buf.getvalue())
    atomic.write_text(os.path.join(out, "results.json"),
                      json.dumps({**meta, "rows": rows}, indent=1, default=float))
