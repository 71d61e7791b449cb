"""Where the CLIP image tower's time goes: time it with one component at a time left out.

Diagnostic companion of ``clip_throughput.py`` (RANDOM weights, same FLOPs as the real
checkpoints). Each row replaces one non-matmul part of every residual block by a no-op at trace
time (QuickGELU -> identity, LayerNorm -> cast, attention core -> pass V through, biases ->
none) and reports its time against the full tower (the baseline of the same run); the last row
keeps only the matmuls. ``full - ablated`` is that part's cost; ``matmuls only`` against the
measured bf16 matmul roofline shows how much a perfectly fused tower could gain.
The numbers are not embeddings of anything: ablated towers compute garbage on purpose.

    python bench/clip_breakdown.py                     # GPU: ViT-B/32 bf16 batch 2048
    python bench/clip_breakdown.py --quick             # CPU smoke test (tiny config)

Writes results/clip_breakdown/{results.csv,results.json} and prints a table.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from unittest import mock

from benchutil import roofline, time_calls, write_results  # noqa: E402  (bench/ is on sys.path)

ABLATIONS = {  # name -> parts left out
    "full": (),
    "no QuickGELU": ("act",),
    "no LayerNorm": ("ln",),
    "no attention core": ("attn",),
    "no biases": ("bias",),
    "matmuls only": ("act", "ln", "attn", "bias"),
}
FIELDS = ["ablation", "model", "dtype", "batch", "ms_per_batch", "img_per_s", "ms_saved_vs_full",
          "frac_of_full", "tflops", "roofline_frac", "xla_flags", "device"]


def _parse():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="CPU smoke test (tiny config)")
    ap.add_argument("--model", default="ViT-B-32")
    ap.add_argument("--batch", type=int, default=2048)
    ap.add_argument("--min-time", type=float, default=1.5)
    ap.add_argument("--attention", default="auto", help="auto | xla | cudnn | pallas")
    ap.add_argument("--out", default="results/clip_breakdown")
    return ap.parse_args()


@contextlib.contextmanager
def ablated(parts):
    """Patch rzjax.clip.layers so traced towers leave ``parts`` out."""
    from rzjax.clip import layers, model

    patches = []
    if "act" in parts:
        patches.append(mock.patch.object(model, "activation_fn", lambda name: lambda x: x))
    if "ln" in parts:
        patches.append(mock.patch.object(layers, "layer_norm",
                                         lambda x, p, eps, out_dtype: x.astype(out_dtype)))
    if "attn" in parts:
        patches.append(mock.patch.object(layers, "_attention_xla", lambda q, k, v, c, d: v))
        patches.append(mock.patch.object(layers.jax.nn, "dot_product_attention",
                                         lambda q, k, v, **kw: v))
        from rzjax.clip import pallas_attention  # layers imports fused_attention at call time

        def v_only(qkv, bias, heads, **kw):
            w = qkv.shape[-1] // 3
            return qkv[..., 2 * w:] + bias[2 * w:]

        patches.append(mock.patch.object(pallas_attention, "fused_attention", v_only))
    if "bias" in parts:
        real = layers.dense
        patches.append(mock.patch.object(layers, "dense", lambda x, w, b, d: real(x, w, None, d)))
    with contextlib.ExitStack() as stack:
        for p in patches:
            stack.enter_context(p)
        yield


def main() -> int:
    """Run the ablations and write results; returns a process exit code."""
    args = _parse()
    import jax
    import jax.numpy as jnp

    import rzjax.clip as clip

    cfg = clip.get_config("tiny" if args.quick else args.model)
    batch = 8 if args.quick else args.batch
    dev = jax.devices()[0]
    device = f"{dev.platform}:{getattr(dev, 'device_kind', '?')}"
    flags = os.environ.get("XLA_FLAGS", "")
    params = clip.init_params(cfg, jax.random.PRNGKey(0))
    params = jax.tree_util.tree_map(lambda x: x.astype(jnp.bfloat16), params)
    px = jax.random.normal(jax.random.PRNGKey(1), (batch, cfg.image_size, cfg.image_size, 3))
    flops = clip.image_flops(cfg) * batch
    roof = roofline(jax, jnp, 1024 if args.quick else 8192, jnp.bfloat16, args.min_time)
    print(f"device {device}; XLA_FLAGS={flags!r}; {cfg.name} bf16 batch {batch}; "
          f"attention={args.attention}; "
          f"bf16 matmul roofline {roof:.0f} TFLOP/s; RANDOM weights")
    rows, full_ms = [], None
    for name, parts in ABLATIONS.items():
        with ablated(parts):  # the patches only need to hold while tracing
            fn = jax.jit(lambda p, x: clip.encode_image(
                p, x, cfg, jnp.bfloat16, attention=args.attention)).lower(
                params, px).compile()
        sec, _ = time_calls(lambda fn=fn: fn(params, px), args.min_time,
                            lambda y: y.block_until_ready())
        ms = sec * 1e3
        full_ms = ms if full_ms is None else full_ms
        tflops = flops / sec / 1e12
        rows.append(dict(ablation=name, model=cfg.name, dtype="bf16", batch=batch,
                         ms_per_batch=round(ms, 3), img_per_s=round(batch / sec, 1),
                         ms_saved_vs_full=round(full_ms - ms, 3),
                         frac_of_full=round(ms / full_ms, 3), tflops=round(tflops, 1),
                         roofline_frac=round(tflops / roof, 3), xla_flags=flags, device=device))
        r = rows[-1]
        print(f"{name:<20} {r['ms_per_batch']:>9.3f} ms {r['img_per_s']:>10,.0f} img/s "
              f"saved {r['ms_saved_vs_full']:>7.3f} ms ({r['frac_of_full']:.2f} of full) "
              f"{r['roofline_frac']:.0%} of roofline", flush=True)
    write_results(args.out, FIELDS, rows,
                  {"device": device, "roofline_tflops": roof, "baseline": "full"})
    print(f"wrote {args.out}/results.csv")
    return 0


if __name__ == "__main__":
    sys.exit(main())
