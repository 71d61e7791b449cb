"""CLIP image-tower throughput: rzjax (JAX) vs transformers + PyTorch (eager, torch.compile).

All rows use RANDOM WEIGHTS (same FLOPs as the real checkpoints) on pre-made pixel batches already
on the device, so only the image tower is timed. A bf16 matmul roofline is measured in the same run
and each row reports the fraction of it reached (fp32 rows: of the fp32 roofline).

    python bench/clip_throughput.py                     # GPU: B/32 + B/16, batch 1/256/2048
    python bench/clip_throughput.py --models ViT-B-32   # one model (merge with --merge)
    python bench/clip_throughput.py --quick             # CPU smoke test, tiny sizes

Writes results/clip_throughput/{results.csv,results.json} and prints a table.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import sys
import time
import traceback

from benchutil import roofline, time_calls  # noqa: E402  (bench/ is on sys.path)

GOAL_IMG_S = 55_000  # ViT-B/32 bf16 batch 2048 on one H100
FIELDS = ["impl", "variant", "model", "dtype", "batch", "img_per_s", "ms_per_batch", "tflops",
          "roofline_frac", "compile_s", "min_cos_vs_fp32", "weights", "device", "note"]


def _parse():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="tiny sizes, CPU smoke test")
    ap.add_argument("--models", default="ViT-B-32,ViT-B-16")
    ap.add_argument("--batches", default="1,256,2048")
    ap.add_argument("--dtypes", default="bf16,fp32")
    ap.add_argument("--no-torch", action="store_true", help="skip transformers + PyTorch rows")
    ap.add_argument("--no-compile", action="store_true", help="skip torch.compile rows")
    ap.add_argument("--no-variants", action="store_true",
                    help="skip the rzjax implementation variants (unrolled, cuDNN and "
                         "Pallas attention)")
    ap.add_argument("--variant-filter", default="",
                    help="only the variants whose attention impl contains this (e.g. pallas)")
    ap.add_argument("--min-time", type=float, default=1.0, help="seconds timed per row")
    ap.add_argument("--time-budget", type=float, default=540.0,
                    help="stop starting new rows after this many seconds (rows left are noted)")
    ap.add_argument("--out", default="results/clip_throughput")
    ap.add_argument("--merge", action="store_true",
                    help="keep rows of other models already in --out (for split runs)")
    return ap.parse_args()


class Bench:
    """Runs rows, keeps results, honours the time budget."""

    def __init__(self, args, device: str):
        self.args, self.device, self.rows = args, device, []
        self.t0 = time.perf_counter()
        self.roof: dict[str, float] = {}

    def over_budget(self) -> bool:
        """True once the time budget is spent."""
        return time.perf_counter() - self.t0 > self.args.time_budget

    def add(self, impl, variant, cfg, dtype, batch, fn_factory, sync, flops_per_img, check=None):
        """Time one configuration; `check(output) -> min cosine` validates its numerics."""
        row = dict(impl=impl, variant=variant, model=cfg.name, dtype=dtype, batch=batch,
                   img_per_s=None, ms_per_batch=None, tflops=None, roofline_frac=None,
                   compile_s=None, min_cos_vs_fp32=None, weights="random", device=self.device,
                   note="")
        if self.over_budget():
            row["note"] = "skipped: time budget"
            self.rows.append(row)
            return row
        try:
            t = time.perf_counter()
            fn = fn_factory()
            out = sync(fn())  # first call: compile (jit / torch.compile) + run
            row["compile_s"] = round(time.perf_counter() - t, 2)
            if check is not None:
                row["min_cos_vs_fp32"] = round(float(check(out)), 6)
            del out
            sec, n = time_calls(fn, self.args.min_time, sync)
            row["img_per_s"] = round(batch / sec, 1)
            row["ms_per_batch"] = round(sec * 1e3, 3)
            tflops = batch * flops_per_img / sec / 1e12
            row["tflops"] = float(f"{tflops:.4g}")
            roof = self.roof.get(dtype)
            if roof:
                row["roofline_frac"] = round(tflops / roof, 3)
            row["note"] = f"{n} timed calls"
        except Exception as e:  # record and continue (e.g. torch.compile or cuDNN failures)
            row["note"] = f"error: {type(e).__name__}: {str(e).splitlines()[0][:200]}"
            traceback.print_exc(limit=2)
        print(_fmt_row(row), flush=True)
        self.rows.append(row)
        gc.collect()
        return row


def rzjax_rows(bench: Bench, models, batches, dtypes):
    """rzjax image tower rows (plus implementation variants at the largest batch in bf16)."""
    import jax
    import jax.numpy as jnp

    import rzjax.clip as clip
    from rzjax.clip.layers import cast_weights, resolve_attention

    jdt = {"bf16": jnp.bfloat16, "fp32": jnp.float32}
    n_ref = 8
    for cfg in models:
        params = clip.init_params(cfg, jax.random.PRNGKey(0))
        flops = clip.image_flops(cfg)
        ref_px = jax.random.normal(jax.random.PRNGKey(7), (n_ref, cfg.image_size,
                                                           cfg.image_size, 3))
        ref = jax.jit(lambda pp, x, cfg=cfg: clip.encode_image(pp, x, cfg, jnp.float32,
                                                               attention="xla"))(params, ref_px)

        def check(out, ref=ref):
            return jnp.min(jnp.sum(out[:n_ref] * ref, axis=-1))

        for dtype in dtypes:
            p = {"visual": cast_weights(params["visual"], jdt[dtype])}
            variants = [{}]
            if dtype == "bf16" and not bench.args.no_variants:
                variants += [{"unroll": True}, {"attention": "xla"},
                             {"attention": "cudnn"}, {"attention": "xla", "unroll": True},
                             {"attention": "cudnn", "unroll": True}]
                # Fused Pallas kernel: off GPU it runs in interpret mode (exact but slow), so
                # only the tiny --quick sizes try it there.
                if jax.default_backend() == "gpu" or bench.args.quick:
                    variants += [{"attention": "pallas"}, {"attention": "pallas", "unroll": True}]
                if bench.args.variant_filter:  # keep the default row and the matching variants
                    variants = [variants[0]] + [
                        kw for kw in variants[1:]
                        if bench.args.variant_filter in kw.get("attention", "")]
            for batch in batches:
                px = jax.random.normal(jax.random.PRNGKey(batch), (batch, cfg.image_size,
                                                                   cfg.image_size, 3))
                px = px.at[:n_ref].set(ref_px) if batch >= n_ref else px
                for kw in variants if batch == max(batches) else variants[:1]:
                    attn = resolve_attention(kw.get("attention", "auto"), jdt[dtype],
                                             cfg.grid**2 + 1)
                    variant = f"{'unrolled' if kw.get('unroll') else 'scan'}/{attn}"
                    variant += " (default)" if not kw else ""
                    if kw and variant.split(" ")[0] in {
                            r["variant"].split(" ")[0] for r in bench.rows
                            if (r["model"], r["dtype"], r["batch"]) == (cfg.name, dtype, batch)}:
                        continue  # same as the default after resolving "auto"
                    def factory(kw=kw, px=px, dtype=dtype, cfg=cfg, p=p):
                        def run(pp, x):
                            return clip.encode_image(pp, x, cfg, jdt[dtype], **kw)

                        f = jax.jit(run)
                        return lambda: f(p, px)

                    bench.add("rzjax", variant, cfg, dtype, batch, factory,
                              lambda x: x.block_until_ready(), flops,
                              check if batch >= n_ref else None)
                del px
            if dtype == "bf16" and not (bench.args.no_variants or bench.args.variant_filter):
                frames_rows(bench, cfg, p, max(batches), flops)
        del params


def frames_rows(bench: Bench, cfg, p, batch: int, flops: float):
    """embed_frames (preprocess + image tower) from uint8 frames: renderer-sized and resized."""
    import jax
    import jax.numpy as jnp

    import rzjax.clip as clip

    s = cfg.image_size
    for h, w in ((s, s), (s * 3 // 2, s * 2)):
        frames = jax.random.randint(jax.random.PRNGKey(h), (batch, h, w, 3), 0, 256,
                                    jnp.int32).astype(jnp.uint8)

        def factory(frames=frames):
            f = jax.jit(lambda pp, x: clip.embed_frames(pp, x, cfg, jnp.bfloat16))
            return lambda: f(p, frames)

        bench.add("rzjax", f"embed_frames u8 {h}x{w}", cfg, "bf16", batch, factory,
                  lambda x: x.block_until_ready(), flops)
        del frames


def torch_rows(bench: Bench, models, batches, dtypes, compile_too: bool):
    """transformers CLIPVisionModelWithProjection rows, eager and torch.compile."""
    import torch
    from transformers import CLIPVisionConfig, CLIPVisionModelWithProjection

    import rzjax.clip as clip

    dev = "cuda" if torch.cuda.is_available() else "cpu"
    tdt = {"bf16": torch.bfloat16, "fp32": torch.float32}

    def sync(x):
        if dev == "cuda":
            torch.cuda.synchronize()
        return x

    for cfg in models:
        hcfg = CLIPVisionConfig(
            hidden_size=cfg.vision_width, intermediate_size=cfg.mlp_ratio * cfg.vision_width,
            num_hidden_layers=cfg.vision_layers, num_attention_heads=cfg.vision_heads,
            image_size=cfg.image_size, patch_size=cfg.patch_size, projection_dim=cfg.embed_dim,
            hidden_act=cfg.activation)
        flops = clip.image_flops(cfg)
        for dtype in dtypes:
            torch.manual_seed(0)
            model = CLIPVisionModelWithProjection(hcfg).to(dev, tdt[dtype]).eval()
            modes = [("eager", None)] + ([("torch.compile", "default")] if compile_too else [])
            for mode, cmode in modes:
                for batch in batches:
                    px = torch.randn(batch, 3, cfg.image_size, cfg.image_size, device=dev,
                                     dtype=tdt[dtype])

                    def factory(px=px, cmode=cmode, model=model):
                        m = model
                        if cmode:
                            torch._dynamo.reset()  # fresh caches: no silent fallback to eager
                            m = torch.compile(model, mode=cmode)

                        def call():
                            with torch.inference_mode():
                                return m(pixel_values=px).image_embeds

                        return call

                    bench.add("transformers+torch", mode, cfg, dtype, batch, factory, sync, flops)
                    del px
            del model
            if dev == "cuda":
                torch.cuda.empty_cache()


def _fmt(v, spec):
    return format(v, spec) if isinstance(v, int | float) else "-"


def _fmt_row(r):
    return (f"{r['impl']:<19} {r['variant']:<24} {r['model']:<9} {r['dtype']:<5} "
            f"{r['batch']:>5} {_fmt(r['img_per_s'], '>11,.0f')} "
            f"{_fmt(r['ms_per_batch'], '>10.2f')} "
            f"{_fmt(r['tflops'], '>7.1f')} {_fmt(r['roofline_frac'], '>6.1%')} "
            f"{_fmt(r['compile_s'], '>7.1f')} {_fmt(r['min_cos_vs_fp32'], '>8.5f')}  {r['note']}")


HEADER = (f"{'impl':<19} {'variant':<24} {'model':<9} {'dtype':<5} {'batch':>5} "
          f"{'img/s':>11} {'ms/batch':>10} {'TFLOP/s':>7} {'roof':>6} {'first_s':>7} "
          f"{'min_cos':>8}  note")


def _tower_only(row) -> bool:
    return not row["variant"].startswith("embed_frames")


def _ratios(rows):
    """rzjax (best variant) vs transformers eager / torch.compile per (model, dtype, batch)."""
    out = []
    keys = sorted({(r["model"], r["dtype"], r["batch"]) for r in rows})
    for key in keys:
        sel = [r for r in rows if (r["model"], r["dtype"], r["batch"]) == key and r["img_per_s"]]
        ours = [r for r in sel if r["impl"] == "rzjax" and _tower_only(r)]
        if not ours:
            continue
        best = max(ours, key=lambda r: r["img_per_s"])
        default = next((r for r in ours if r["variant"].endswith("(default)")), best)
        entry = dict(model=key[0], dtype=key[1], batch=key[2], rzjax_default=default["img_per_s"],
                     rzjax_best=best["img_per_s"], rzjax_best_variant=best["variant"])
        for mode in ("eager", "torch.compile"):
            ref = next((r for r in sel if r["impl"] != "rzjax" and r["variant"] == mode), None)
            if ref:
                entry[f"vs_{mode}"] = round(default["img_per_s"] / ref["img_per_s"], 2)
        out.append(entry)
    return out


def main():
    """Run the benchmark and write the results."""
    args = _parse()
    if args.quick:
        os.environ.setdefault("JAX_PLATFORMS", "cpu")
    if not args.no_torch:  # share the GPU with PyTorch: no JAX preallocation, JAX pool capped
        os.environ["XLA_PYTHON_CLIENT_PREALLOCATE"] = "false"
        os.environ["XLA_PYTHON_CLIENT_MEM_FRACTION"] = "0.45"
        print("JAX memory: no preallocation, capped at 45% (the rest is for PyTorch)")
    import jax
    import jax.numpy as jnp

    import rzjax.clip as clip

    dev = jax.devices()[0]
    device = f"{dev.platform}:{getattr(dev, 'device_kind', '?')}"
    if args.quick:
        models = [clip.get_config("tiny", image_size=64, patch_size=16)]
        batches = [1, 8]
        roof_n = 512
        args.min_time = min(args.min_time, 0.2)
    else:
        models = [clip.get_config(m.strip()) for m in args.models.split(",") if m.strip()]
        batches = [int(b) for b in args.batches.split(",")]
        roof_n = 8192
    dtypes = [d.strip() for d in args.dtypes.split(",")]
    bench = Bench(args, device)
    print(f"device {device}; jax {jax.__version__}; python {platform.python_version()}; "
          f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}; "
          "ALL WEIGHTS RANDOM (same FLOPs as the real checkpoints)")
    for d, jd in (("bf16", jnp.bfloat16), ("fp32", jnp.float32)):
        if d in dtypes:
            bench.roof[d] = float(f"{roofline(jax, jnp, roof_n, jd, args.min_time):.4g}")
            print(f"measured {d} matmul roofline ({roof_n}^3): {bench.roof[d]} TFLOP/s", flush=True)
    for cfg in models:
        print(f"{cfg.name}: {clip.image_flops(cfg) / 1e9:.2f} GFLOP per image")
    print(HEADER)
    # Most important rows first (bf16), so a time-budget cut drops the least useful ones.
    for d in dtypes:
        rzjax_rows(bench, models, batches, [d])
        if not args.no_torch:
            try:
                torch_rows(bench, models, batches, [d], compile_too=not args.no_compile)
            except ImportError as e:
                print(f"transformers/torch unavailable: {e}")
    _write(args, bench, models)


def _write(args, bench, models):
    """Print the table and ratios, write results.csv / results.json."""
    import rzjax.clip as clip

    rows = bench.rows
    gflop = {c.name: round(clip.image_flops(c) / 1e9, 2) for c in models}
    names = set(gflop)
    os.makedirs(args.out, exist_ok=True)
    jpath, cpath = os.path.join(args.out, "results.json"), os.path.join(args.out, "results.csv")
    roof = {bench.device: bench.roof}
    if args.merge and os.path.exists(jpath):
        with open(jpath) as f:
            old = json.load(f)
        rows = [r for r in old.get("rows", []) if r["model"] not in names] + rows
        roof = {**old.get("roofline_tflops", {}), **roof}
        gflop = {**old.get("gflop_per_image", {}), **gflop}
    torch_version = torch_device = None
    try:
        import torch

        torch_version = torch.__version__
        if torch.cuda.is_available():
            torch_device = torch.cuda.get_device_name(0)
    except ImportError:
        pass
    summary = dict(
        weights="RANDOM (same FLOPs as real checkpoints)", roofline_tflops=roof,
        gflop_per_image=gflop,
        goal=f"ViT-B-32 bf16 batch 2048 >= {GOAL_IMG_S} img/s on H100",
        ratios=_ratios(rows), torch=torch_version, torch_device=torch_device,
        jax_device=bench.device, argv=sys.argv[1:], xla_flags=os.environ.get("XLA_FLAGS", ""),
        rows=rows)
    from rzjax import atomic  # local: bench sets XLA flags before rzjax loads

    atomic.write_text(jpath, json.dumps(summary, indent=2))
    atomic.write_rows(cpath, rows, FIELDS)
    print("\n" + HEADER)
    for r in rows:
        print(_fmt_row(r))
    print("\nratios (rzjax default variant / transformers):")
    for e in summary["ratios"]:
        print("  " + ", ".join(f"{k}={v}" for k, v in e.items()))
    goal = [r for r in rows if r["impl"] == "rzjax" and r["model"] == "ViT-B-32" and _tower_only(r)
            and r["dtype"] == "bf16" and r["batch"] == 2048 and r["img_per_s"]]
    if goal:
        best = max(goal, key=lambda r: r["img_per_s"])
        print(f"goal {summary['goal']}: best {best['img_per_s']:,.0f} img/s ({best['variant']}) "
              f"-> {'MET' if best['img_per_s'] >= GOAL_IMG_S else 'NOT MET'} on {best['device']}")
    print(f"wrote {cpath} and {jpath}")


if __name__ == "__main__":
    main()
