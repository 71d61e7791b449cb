"""Render throughput: rzjax.render (pure JAX, batched) vs MuJoCo's own renderer, same run.

For each scene (the primitives test scene and every task scene that rzjax.tasks can build)
and each resolution x env count, renders batches of distinct states with `render_batch`
(default RenderOptions: shadows on) and reports frames/s, XLA's working set, the process's
peak device memory, and MuJoCo's mujoco.Renderer frames/s on a loop of single frames at the
same resolution (EGL on the GPU machine, OSMesa on CPU), plus the ratio.

GPU:  MUJOCO_GL=egl python bench/render_throughput.py --save-frames
CPU:  MUJOCO_GL=osmesa python bench/render_throughput.py --quick
Writes results/render_throughput/results.{csv,json} (and docs/frames/*.png with
--save-frames). A time budget keeps the run short: configurations are measured in priority
order (224 px at 1024 envs for every scene first) and the rest are listed as skipped.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.resources
import json
import os
import pathlib
import time
import types

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
PRIORITY = ["push_cube", "primitives", "stack_cube", "peg_insertion", "open_drawer", "anymal_reach"]


def _load_scenes(names):
    """[(name, mj_model, camera, note)] for the primitives scene and the buildable tasks."""
    import mujoco

    scenes, notes = [], []
    for name in names:
        if name == "primitives":
            path = importlib.resources.files("rzjax.assets") / "scenes" / "primitives.xml"
            scenes.append((name, mujoco.MjModel.from_xml_path(str(path)), "front"))
            continue
        try:
            from rzjax import tasks

            task = tasks.make(name)
            scenes.append((name, task.mj_model, task.camera))
        except Exception as e:  # noqa: BLE001 - report any task that cannot be built, go on
            notes.append(f"{name}: skipped ({type(e).__name__}: {str(e)[:120]})")
    return scenes, notes


def _states(model, n_distinct, seed=0):
    """Host MuJoCo states near the keyframe / qpos0 with joint noise, as stacked arrays."""
    import mujoco

    rng = np.random.default_rng(seed)
    data = mujoco.MjData(model)
    fields = {k: [] for k in ("geom_xpos", "geom_xmat", "cam_xpos", "cam_xmat", "xpos", "xmat")}
    datas = []
    for _ in range(n_distinct):
        if model.nkey:
            mujoco.mj_resetDataKeyframe(model, data, 0)
        else:
            mujoco.mj_resetData(model, data)
        for j in range(model.njnt):
            if model.jnt_type[j] in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                data.qpos[model.jnt_qposadr[j]] += rng.uniform(-0.15, 0.15)
        mujoco.mj_forward(model, data)
        for k in fields:
            fields[k].append(np.array(getattr(data, k), np.float32))
        d = mujoco.MjData(model)
        d.qpos[:] = data.qpos
        mujoco.mj_forward(model, d)
        datas.append(d)
    return {k: np.stack(v) for k, v in fields.items()}, datas


def _tile(stacked, n):
    reps = -(-n // next(iter(stacked.values())).shape[0])
    return types.SimpleNamespace(**{k: np.concatenate([v] * reps)[:n] for k, v in stacked.items()})


def _peak_device_mb():
    import jax

    stats = jax.devices()[0].memory_stats() or {}
    peak = stats.get("peak_bytes_in_use")
    return None if peak is None else peak / 2**20


def _bench_rzjax(scene, batch, camera, res, options, min_time, compile_only=False):
    """(frames/s, ms per batch, compile s, XLA temp MB, last frames) for one configuration."""
    import jax

    from rzjax import render as rz

    data = jax.device_put(vars(batch))  # a dict pytree; render_batch reads attributes
    fn = jax.jit(
        lambda s, d: rz.render_batch(s, types.SimpleNamespace(**d), camera, res, res, options)
    )
    t0 = time.perf_counter()
    compiled = fn.lower(scene, data).compile()
    compile_s = time.perf_counter() - t0
    mem = compiled.memory_analysis()
    temp_mb = None if mem is None else (mem.temp_size_in_bytes + mem.output_size_in_bytes) / 2**20
    if compile_only:
        return float("nan"), float("nan"), compile_s, temp_mb, None
    frames = jax.block_until_ready(compiled(scene, data))
    n, t0 = 0, time.perf_counter()
    while True:
        out = compiled(scene, data)
        n += 1
        if n >= 3 and time.perf_counter() - t0 >= min_time:
            break
    jax.block_until_ready(out)
    dt = time.perf_counter() - t0
    n_envs = data["geom_xpos"].shape[0]
    return n * n_envs / dt, 1000 * dt / n, compile_s, temp_mb, np.asarray(frames[:1])


def _bench_mujoco(model, datas, camera, res, n_frames):
    """mujoco.Renderer frames/s (update_scene + render + read-back per frame) or an error."""
    import mujoco

    try:
        renderer = mujoco.Renderer(model, res, res)
    except Exception as e:  # noqa: BLE001 - no GL context: report, keep benchmarking JAX
        return None, f"mujoco.Renderer unavailable: {type(e).__name__}: {str(e)[:100]}", None
    try:
        renderer.update_scene(datas[0], camera)
        first = renderer.render().copy()
        t0 = time.perf_counter()
        for i in range(n_frames):
            renderer.update_scene(datas[i % len(datas)], camera)
            renderer.render()
        fps = n_frames / (time.perf_counter() - t0)
    finally:
        renderer.close()
    return fps, "", first


def main(argv=None):
    """Run the benchmark and write the table, CSV and JSON."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--quick", action="store_true", help="tiny CPU run to validate the script")
    p.add_argument("--resolutions", type=int, nargs="+", default=None)
    p.add_argument("--envs", type=int, nargs="+", default=None)
    p.add_argument("--scenes", nargs="+", default=None, help=f"subset of {PRIORITY}")
    p.add_argument(
        "--full-grid",
        action="store_true",
        help="every resolution x env count (default: every env count at the largest "
        "resolution, the other resolutions at the middle env count)",
    )
    p.add_argument("--mujoco-frames", type=int, default=None)
    p.add_argument("--min-time", type=float, default=None, help="seconds timed per config")
    p.add_argument("--time-budget", type=float, default=None, help="stop starting configs after")
    p.add_argument("--no-shadows", action="store_true", help="RenderOptions(shadows=False)")
    p.add_argument("--no-extra", action="store_true", help="skip the shadows-off extra row")
    p.add_argument("--save-frames", action="store_true", help="write docs/frames/<scene>.png")
    p.add_argument("--compile-only", action="store_true",
                   help="only compile every configuration (fills JAX_COMPILATION_CACHE_DIR so "
                        "parallel per-scene warm-up runs cut a timed run's compile time)")
    p.add_argument("--out", default=str(ROOT / "results" / "render_throughput"))
    args = p.parse_args(argv)

    os.environ.setdefault("MUJOCO_GL", "osmesa" if args.quick else "egl")
    import jax

    from rzjax import render as rz

    quick = args.quick
    resolutions = args.resolutions or ([32, 64] if quick else [64, 128, 224])
    envs = args.envs or ([2, 4] if quick else [256, 1024, 4096])
    names = args.scenes or (["primitives", "push_cube"] if quick else PRIORITY)
    mj_frames = args.mujoco_frames or (20 if quick else 300)
    min_time = args.min_time if args.min_time is not None else (0.2 if quick else 1.0)
    budget = args.time_budget if args.time_budget is not None else (600 if quick else 300)
    options = rz.RenderOptions(shadows=not args.no_shadows)
    device = f"{jax.devices()[0].platform}:{jax.devices()[0].device_kind}"

    # Breadth first, so a time-limited run still covers every scene: the largest resolution
    # at the middle env count for all scenes, then the other env counts, then the other
    # resolutions at the middle env count (every resolution x env count with --full-grid).
    big, mid = max(resolutions), envs[len(envs) // 2]
    tiers = [(big, mid, options)] + [(big, n, options) for n in envs if n != mid]
    tiers += [(r, mid, options) for r in sorted(resolutions, reverse=True) if r != big]
    if args.full_grid:
        tiers += [(r, n, options) for r in sorted(resolutions, reverse=True) for n in envs
                  if (r, n, options) not in tiers]  # fmt: skip
    if options.shadows and not args.no_extra:
        # What shadows cost: the first scene again at the headline size without them.
        tiers.insert(1, (big, mid, dataclasses.replace(options, shadows=False)))

    t_start = time.perf_counter()
    loaded, notes = _load_scenes(names)
    prepared = []
    for name, model, camera in loaded:
        stacked, datas = _states(model, 16)
        prepared.append((name, model, camera, rz.build_scene(model, options), stacked, datas))
    rows, frames_dir, mj_cache = [], ROOT / "docs" / "frames", {}
    for res, n_env, opts in tiers:
        for name, model, camera, scene, stacked, datas in prepared:
            if not opts.shadows and options.shadows and name != prepared[0][0]:
                continue
            row = dict(scene=name, camera=camera, geoms=scene.n_geoms,
                       triangles=scene.n_triangles, resolution=res, envs=n_env,
                       shadows=opts.shadows, device=device)  # fmt: skip
            if args.compile_only:  # every configuration: the time budget is for timed runs
                comp = _bench_rzjax(scene, _tile(stacked, n_env), camera, res, opts, 0, True)[2]
                print(f"compiled {name} {res}px x {n_env} envs in {comp:.1f} s", flush=True)
                continue
            if time.perf_counter() - t_start > budget:
                rows.append({**row, "note": "skipped: time budget"})
                continue
            if (name, res) not in mj_cache:
                mj_cache[name, res] = _bench_mujoco(model, datas, camera, res, mj_frames)
            mj_fps, mj_note, mj_first = mj_cache[name, res]
            try:
                fps, ms, comp, temp, first = _bench_rzjax(
                    scene, _tile(stacked, n_env), camera, res, opts, min_time
                )
            except Exception as e:  # noqa: BLE001 - e.g. out of memory: record and go on
                rows.append({**row, "note": f"failed: {type(e).__name__}: {str(e)[:160]}"})
                print(_fmt(rows[-1]), flush=True)
                continue
            peak = _peak_device_mb()
            rows.append({
                **row, "frames_per_s": round(fps, 1), "ms_per_batch": round(ms, 3),
                "compile_s": round(comp, 2),
                "xla_working_set_mb": None if temp is None else round(temp, 1),
                "peak_device_mb": None if peak is None else round(peak, 1),
                "mujoco_frames_per_s": None if mj_fps is None else round(mj_fps, 1),
                "speedup_vs_mujoco": None if not mj_fps else round(fps / mj_fps, 2),
                "note": mj_note,
            })  # fmt: skip
            if args.save_frames and (res, n_env, opts) == tiers[0]:
                frames_dir.mkdir(parents=True, exist_ok=True)
                from PIL import Image

                from rzjax import atomic

                with atomic.atomic_path(frames_dir / f"{name}.png") as tmp:
                    Image.fromarray(first[0]).save(tmp)
                if mj_first is not None:
                    with atomic.atomic_path(frames_dir / f"{name}_mujoco.png") as tmp:
                        Image.fromarray(mj_first).save(tmp)
            print(_fmt(rows[-1]), flush=True)
    if args.compile_only:
        return
    rows.sort(key=lambda r: (names.index(r["scene"]), -r["resolution"], r["envs"], r["shadows"]))

    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    from rzjax import atomic  # local: bench sets XLA flags before rzjax loads

    atomic.write_rows(out / "results.csv", rows, keys)
    meta = dict(device=device, options=str(options), notes=notes, mujoco_frames=mj_frames,
                wall_s=round(time.perf_counter() - t_start, 1), quick=quick,
                peak_device_mb="process peak so far (cumulative, jax memory_stats)",
                xla_working_set_mb="compiled.memory_analysis(): temp + output of the config",
                mujoco="mujoco.Renderer, one context: update_scene + render + read-back",
                compile_s="lower + compile; a cache load when JAX_COMPILATION_CACHE_DIR was "
                          "warmed by --compile-only runs",
                compilation_cache=os.environ.get("JAX_COMPILATION_CACHE_DIR"),
                )  # fmt: skip
    atomic.write_text(out / "results.json", json.dumps({"meta": meta, "rows": rows}, indent=1))
    print("\n" + _table(rows))
    for n in notes:
        print("note:", n)
    print(f"wrote {out / 'results.csv'} and results.json ({meta['wall_s']} s)")


def _fmt(r):
    return ", ".join(f"{k}={v}" for k, v in r.items() if k not in ("device", "camera"))


def _table(rows):
    cols = ["scene", "resolution", "envs", "shadows", "frames_per_s", "mujoco_frames_per_s",
            "speedup_vs_mujoco", "ms_per_batch", "compile_s", "xla_working_set_mb",
            "peak_device_mb", "note"]  # fmt: skip
    cells = [[str(r.get(c, "")) if r.get(c) is not None else "n/a" for c in cols] for r in rows]
    width = [max(len(c), *(len(x[i]) for x in cells)) for i, c in enumerate(cols)]
    line = lambda xs: " | ".join(x.ljust(w) for x, w in zip(xs, width, strict=True))
    return "\n".join([line(cols), line(["-" * w for w in width])] + [line(x) for x in cells])


if __name__ == "__main__":
    main()
