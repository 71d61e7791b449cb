"""Attention core of one CLIP image-tower layer: fused Pallas kernel vs cuDNN vs XLA.

Times only what sits between the QKV gemm and the out-projection gemm at the ViT-B/32 shape
(B=2048, T=50, 12 heads, Dh=64, bf16): the fused Pallas kernel (bias + attention from the
pre-bias fused QKV) for several heads-per-program / num_warps settings, against the baseline
cuDNN flash attention (q, k, v already biased and dense, so its bias adds are NOT counted) and
the XLA einsum/softmax path (bias add included). ``floor_ms`` is the kernel's HBM traffic (read
qkv once, write o) at the copy bandwidth measured in the same run. Every row's output is
checked against the fp32 XLA reference (max abs error).

    python bench/clip_attention_kernel.py            # GPU
    python bench/clip_attention_kernel.py --quick    # CPU smoke test (interpret mode, tiny)

Writes results/clip_attention_kernel/{results.csv,results.json} and prints a table.
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback

from benchutil import time_calls, write_results  # noqa: E402  (bench/ is on sys.path)

FIELDS = ["impl", "heads_per_program", "num_warps", "ms", "floor_ms", "x_floor", "speedup_vs_cudnn",
          "max_abs_err", "batch", "seq", "heads", "head_dim", "causal", "device", "note"]


def _parse():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="CPU smoke test (interpret mode)")
    ap.add_argument("--batch", type=int, default=2048)
    ap.add_argument("--seq", type=int, default=50)
    ap.add_argument("--heads", type=int, default=12)
    ap.add_argument("--head-dim", type=int, default=64)
    ap.add_argument("--causal", action="store_true")
    ap.add_argument("--min-time", type=float, default=0.5)
    ap.add_argument("--out", default="results/clip_attention_kernel")
    return ap.parse_args()


def main() -> int:
    """Run the comparison and write results; returns a process exit code."""
    args = _parse()
    if args.quick:
        os.environ.setdefault("JAX_PLATFORMS", "cpu")
    import jax
    import jax.numpy as jnp

    from rzjax.clip.layers import _attention_xla
    from rzjax.clip.pallas_attention import fused_attention, split_biased_qkv

    gpu = jax.default_backend() == "gpu"
    b, t, h, d = args.batch, args.seq, args.heads, args.head_dim
    configs = [(g, nw) for g in (1, 2, 3, 4, 6) for nw in (4, 8) if h % g == 0]
    if args.quick:
        b, args.min_time = 2, 0.05
        configs = configs[:3]
    w, causal = h * d, args.causal
    dev = jax.devices()[0]
    device = f"{dev.platform}:{getattr(dev, 'device_kind', '?')}"
    k1, k2 = jax.random.split(jax.random.PRNGKey(0))
    qkv = jax.random.normal(k1, (b, t, 3 * w), jnp.float32).astype(jnp.bfloat16)
    bias = (0.5 * jax.random.normal(k2, (3 * w,))).astype(jnp.bfloat16)
    q32, k32, v32 = split_biased_qkv(qkv.astype(jnp.float32), bias.astype(jnp.float32), h)
    ref = jax.jit(lambda q, k, v: _attention_xla(q, k, v, causal, jnp.float32))(q32, k32, v32)
    ref = ref.reshape(b, t, w)
    del q32, k32, v32
    sync = lambda x: x.block_until_ready()

    # Copy bandwidth of this device, measured on an array the size of qkv (read + write).
    copy = jax.jit(lambda x: x + jnp.asarray(1, x.dtype))
    sec, _ = time_calls(lambda: copy(qkv), args.min_time, sync)
    bandwidth = 2 * qkv.size * qkv.dtype.itemsize / sec
    floor_ms = (qkv.size + b * t * w) * qkv.dtype.itemsize / bandwidth * 1e3
    print(f"device {device}; jax {jax.__version__}; B={b} T={t} H={h} Dh={d} causal={causal}; "
          f"copy bandwidth {bandwidth / 1e9:.0f} GB/s; HBM floor {floor_ms:.3f} ms")

    dense = [(qkv[..., i * w:(i + 1) * w] + bias[i * w:(i + 1) * w]).reshape(b, t, h, d)
             for i in range(3)]
    cudnn = jax.jit(lambda q, k, v: jax.nn.dot_product_attention(
        q, k, v, is_causal=causal, implementation="cudnn").reshape(b, t, w))
    xla = jax.jit(lambda x, bb: _attention_xla(
        *split_biased_qkv(x, bb, h), causal, jnp.bfloat16).reshape(b, t, w))
    cases = [("cudnn", None, None, lambda: cudnn(*dense)),
             ("xla", None, None, lambda: xla(qkv, bias))]
    for g, nw in configs:
        f = jax.jit(lambda x, bb, g=g, nw=nw: fused_attention(
            x, bb, h, causal=causal, interpret=not gpu, heads_per_program=g, num_warps=nw))
        cases.append(("pallas", g, nw, lambda f=f: f(qkv, bias)))
    rows = []
    for impl, g, nw, fn in cases:
        row = dict(impl=impl, heads_per_program=g, num_warps=nw, ms=None,
                   floor_ms=round(floor_ms, 4), x_floor=None, speedup_vs_cudnn=None,
                   max_abs_err=None, batch=b, seq=t, heads=h, head_dim=d, causal=causal,
                   device=device, note="")
        if impl == "cudnn" and not gpu:
            row["note"] = "skipped: cuDNN needs a GPU"
            rows.append(row)
            print(f"{impl:<7} {row['note']}")
            continue
        try:
            out = sync(fn())
            row["max_abs_err"] = float(jnp.max(jnp.abs(out.astype(jnp.float32) - ref)))
            sec, n = time_calls(fn, args.min_time, sync)
            row["ms"] = round(sec * 1e3, 4)
            row["x_floor"] = round(sec * 1e3 / floor_ms, 2)
            row["note"] = f"{n} timed calls"
        except Exception as e:  # record and continue: one failing config must not hide the rest
            row["note"] = f"error: {type(e).__name__}: {str(e).splitlines()[0][:200]}"
            traceback.print_exc(limit=2)
        rows.append(row)
        print(f"{impl:<7} G={g!s:<4} warps={nw!s:<4} {row['ms']!s:>9} ms  "
              f"x_floor={row['x_floor']!s:<6} err={row['max_abs_err']!s:<10} {row['note']}",
              flush=True)
    base = next((r["ms"] for r in rows if r["impl"] == "cudnn" and r["ms"]), None)
    for r in rows:
        if base and r["ms"]:
            r["speedup_vs_cudnn"] = round(base / r["ms"], 2)
    best = min((r for r in rows if r["impl"] == "pallas" and r["ms"]), key=lambda r: r["ms"],
               default=None)
    if best:
        print(f"best pallas: G={best['heads_per_program']} warps={best['num_warps']} "
              f"{best['ms']} ms ({best['x_floor']}x floor"
              + (f", {best['speedup_vs_cudnn']}x vs cuDNN)" if best["speedup_vs_cudnn"] else ")"))
    write_results(args.out, FIELDS, rows, {"device": device, "baseline": "cudnn",
                                           "copy_gb_s": bandwidth / 1e9, "argv": sys.argv[1:]})
    print(f"wrote {args.out}/results.csv")
    return 0


if __name__ == "__main__":
    sys.exit(main())
