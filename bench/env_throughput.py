"""State-only env throughput of every rzjax task in MJX vs MuJoCo CPU (one core).

Each row steps ``jit(vmap(step))`` inside one ``lax.scan`` with uniform random actions in
[-1, 1] (no auto-reset: state-only physics + reward + observation cost). The baseline of the
same run is MuJoCo's C ``mj_step`` on one CPU core for the same model and controller (the
task's substeps per control step, random pd_joint_delta_pos targets), so each row reports
``ratio = mjx env-steps/s / cpu env-steps/s``. Tasks that fail to build are listed with the
error and skipped.

    python bench/env_throughput.py                          # GPU: 1024 / 4096 / 8192 envs
    python bench/env_throughput.py --tasks push_cube --envs 4096
    python bench/env_throughput.py --quick                  # CPU smoke test (tiny sizes)
    python bench/env_throughput.py --tasks push_cube --envs 4096 \
        --variants "base;ls_iterations=4;sim_dt=0.0125"     # solver-setting variants (ratios)

    python bench/env_throughput.py --tasks push_cube,peg_insertion --impl jax,warp
                                                            # both physics backends, same card

``--impl`` runs every row once per physics backend (``TaskConfig.impl``); each row after the
first backend's also reports ``vs_first_impl``, its env-steps/s over the first backend's at the
same task, variant and env count. ``--variants`` takes ``;``-separated override sets
(``k=v,k=v``, passed to ``rzjax.tasks.make``; ``base`` = the task's defaults); each variant row
also reports its ratio to ``base``. XLA flags
(e.g. ``XLA_FLAGS=--xla_gpu_triton_gemm_any=true``) are recorded in every row.

Writes results/env_throughput/{results.csv,results.json} and prints a table.
Goal (issue 4): >= 300k env-steps/s for push_cube at 4096 envs on one H100.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
import traceback

from benchutil import add_impl_flag, parse_variants, write_results  # noqa: E402  (bench/ on path)

GOAL = {"push_cube": (4096, 300_000)}
FIELDS = ["task", "impl", "variant", "num_envs", "steps", "env_steps_per_s", "compile_s", "run_s",
          "cpu_env_steps_per_s", "ratio", "substeps", "vs_base", "vs_first_impl", "xla_flags",
          "device", "note"]


def _parse():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="tiny sizes, CPU smoke test")
    ap.add_argument("--tasks", default="", help="comma list (default: all registered tasks)")
    ap.add_argument("--envs", default="1024,4096,8192")
    ap.add_argument("--steps", type=int, default=100, help="control steps per timed scan")
    ap.add_argument("--repeats", type=int, default=3, help="timed scans per row (best kept)")
    ap.add_argument("--cpu-steps", type=int, default=400, help="control steps of the CPU baseline")
    ap.add_argument("--variants", default="base",
                    help="';'-separated override sets 'k=v,k=v' ('base' = task defaults)")
    add_impl_flag(ap)
    ap.add_argument("--skip-cpu", action="store_true", help="skip the MuJoCo CPU baseline")
    ap.add_argument("--compile-only", action="store_true",
                    help="only compile every row (fills JAX_COMPILATION_CACHE_DIR so parallel "
                         "per-task warm-up runs cut a timed run's compile time)")
    ap.add_argument("--out", default="results/env_throughput")
    return ap.parse_args()


def cpu_baseline(env, steps: int, seed: int = 0) -> float:
    """MuJoCo C env-steps/s on one core: random pd_joint_delta_pos actions, same substeps."""
    import jax
    import mujoco
    import numpy as np

    m = env.mj_model
    d = mujoco.MjData(m)
    d0 = jax.jit(env.reset)(jax.random.PRNGKey(seed)).pipeline_state
    d.qpos[:] = np.asarray(d0.qpos)
    d.ctrl[:] = np.asarray(d0.ctrl)
    if m.nmocap:
        d.mocap_pos[:] = np.asarray(d0.mocap_pos)
        d.mocap_quat[:] = np.asarray(d0.mocap_quat)
    mujoco.mj_forward(m, d)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (steps, env.action_size))
    ctrl_fn = _cpu_controller(env)
    n_sub = env.config.n_substeps
    t = time.perf_counter()
    for k in range(steps):
        d.ctrl[:] = ctrl_fn(d, actions[k])
        for _ in range(n_sub):
            mujoco.mj_step(m, d)
    return steps / (time.perf_counter() - t)


def _cpu_controller(env):
    """The task's action -> ctrl map in NumPy (Panda delta-joint, or the task's own map)."""
    import numpy as np

    idx = getattr(env, "idx", None)
    if idx is not None and env.action_size == 8:  # Panda pd_joint_delta_pos
        qadr = np.asarray(idx.qpos)

        def panda_ctrl(d, a):
            q = d.qpos[qadr]
            g = 0.015 + 0.025 * a[7]
            return np.concatenate([q[:7] + 0.1 * a[:7], [g, g]])[: len(d.ctrl)]

        return panda_ctrl
    cpu_ctrl = getattr(env, "cpu_ctrl", None)  # tasks with other controllers may provide one
    if cpu_ctrl is not None:
        return cpu_ctrl
    lo, hi = env.mj_model.actuator_ctrlrange.T
    return lambda d, a: lo + (hi - lo) * (np.resize(a, len(lo)) + 1) / 2


def mjx_row(env, n: int, steps: int, repeats: int,
            compile_only: bool = False) -> tuple[float, float, float]:
    """(env-steps/s, compile s, best run s) of a scan of ``steps`` batched random steps."""
    import jax
    import jax.numpy as jnp

    step = jax.vmap(env.step)

    def rollout(state, rng):
        def body(carry, _):
            s, k = carry
            k, sub = jax.random.split(k)
            a = jax.random.uniform(sub, (n, env.action_size), minval=-1.0, maxval=1.0)
            return (step(s, a), k), None

        (state, _), _ = jax.lax.scan(body, (state, rng), None, length=steps)
        return state

    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), n))
    jax.block_until_ready(state)
    t = time.perf_counter()
    fn = jax.jit(rollout).lower(state, jax.random.PRNGKey(1)).compile()
    compile_s = time.perf_counter() - t
    if compile_only:
        return float("nan"), compile_s, float("nan")
    best = float("inf")
    rng = jax.random.PRNGKey(2)
    out = fn(state, rng)  # warm-up
    jax.block_until_ready(out)
    for r in range(repeats):
        t = time.perf_counter()
        out = fn(state, jax.random.fold_in(rng, r))
        jax.block_until_ready(out.obs)
        best = min(best, time.perf_counter() - t)
    if not bool(jnp.all(jnp.isfinite(out.obs))):
        raise FloatingPointError("non-finite observations after the timed rollout")
    return n * steps / best, compile_s, best


def main() -> int:
    """Run the benchmark and write results; returns a process exit code."""
    args = _parse()
    import jax

    import rzjax.tasks as tasks
    from rzjax.tasks.base import MjxTask

    if args.quick:
        args.envs, args.steps, args.repeats, args.cpu_steps = "4,16", 5, 1, 40
    names = [t for t in args.tasks.split(",") if t] or tasks.names(MjxTask)
    envs = [int(x) for x in args.envs.split(",")]
    variants = parse_variants(args.variants)
    impls = args.impl
    device = f"{jax.devices()[0].device_kind} ({jax.default_backend()})"
    flags = os.environ.get("XLA_FLAGS", "")
    rows, skipped = [], {}
    for name in names:
        cpu = {}  # the MuJoCo C baseline does not depend on the backend: once per variant
        first_sps = {}
        for impl in impls:
            base_sps = {}
            for label, overrides in variants:
                key = name if label == "base" else f"{name}[{label}]"
                key = key if impl == impls[0] else f"{key}<{impl}>"
                try:
                    env = tasks.make(name, **_backend(overrides, impl, max(envs)))
                except Exception as exc:  # unknown override, a broken build, no warp here
                    skipped[key] = f"{type(exc).__name__}: {exc}"
                    print(f"[skip] {key}: {skipped[key]}", file=sys.stderr)
                    continue
                if args.compile_only:
                    for n in envs:
                        comp = mjx_row(env, n, args.steps, args.repeats, compile_only=True)[1]
                        print(f"compiled {key} x {n} envs in {comp:.1f} s", flush=True)
                    continue
                if label not in cpu:
                    cpu[label] = (float("nan") if args.skip_cpu
                                  else cpu_baseline(env, args.cpu_steps))
                for n in envs:
                    row = {"task": name, "impl": impl, "variant": label, "num_envs": n,
                           "steps": args.steps, "cpu_env_steps_per_s": cpu[label],
                           "substeps": env.config.n_substeps, "xla_flags": flags,
                           "device": device, "note": ""}
                    try:
                        sps, comp, run_s = mjx_row(env, n, args.steps, args.repeats)
                        row.update(env_steps_per_s=sps, compile_s=comp, run_s=run_s,
                                   ratio=sps / cpu[label])
                        if label == "base":
                            base_sps[n] = sps
                        if n in base_sps:
                            row["vs_base"] = sps / base_sps[n]
                        if impl == impls[0]:
                            first_sps[label, n] = sps
                        elif (label, n) in first_sps:
                            row["vs_first_impl"] = sps / first_sps[label, n]
                        goal = GOAL.get(name)
                        if goal and goal[0] == n:
                            row["note"] = (f"goal {goal[1]:,}/s: "
                                           f"{'met' if sps >= goal[1] else 'NOT met'}")
                    except Exception as exc:  # e.g. out of memory at 8192 envs: keep the rest
                        traceback.print_exc()
                        row["note"] = f"{type(exc).__name__}: {str(exc)[:200]}"
                    rows.append(row)
                    print(_fmt(row), flush=True)
                    _write(args.out, rows, skipped, device)  # keep finished rows if cut short
    if args.compile_only:
        return 0
    _write(args.out, rows, skipped, device)
    print(_table(rows, skipped))
    return 0


def _backend(overrides: dict, impl: str, most_envs: int) -> dict:
    """``overrides`` with ``impl``; warp's shared contact buffer sized for ``most_envs``."""
    from rzjax.tasks.base import TaskConfig

    out = {**overrides, "impl": impl}
    if impl == "warp" and most_envs > TaskConfig.warp_max_envs:
        out.setdefault("warp_max_envs", most_envs)
    return out


def _fmt(r: dict) -> str:
    sps = r.get("env_steps_per_s")
    name = r["task"] if r.get("variant", "base") == "base" else f"{r['task']}[{r['variant']}]"
    name = name if r.get("impl", "jax") == "jax" else f"{name}<{r['impl']}>"
    if sps is None:
        return f"{name:<40} {r['num_envs']:>6}  failed: {r['note']}"
    vs = r.get("vs_base")
    vs = f"{vs:>7.2f}x" if vs is not None else f"{'-':>8}"
    vi = r.get("vs_first_impl")
    vi = f"{vi:>7.2f}x" if vi is not None else f"{'-':>8}"
    return (f"{name:<40} {r['num_envs']:>6} {sps:>14,.0f} {r['compile_s']:>9.1f} "
            f"{r['cpu_env_steps_per_s']:>12,.0f} {r['ratio']:>8.1f}x {vs} {vi}  {r['note']}")


def _table(rows, skipped) -> str:
    head = (f"{'task[variant]':<40} {'envs':>6} {'env-steps/s':>14} {'compile s':>9} "
            f"{'cpu 1-core/s':>12} {'vs cpu':>9} {'vs base':>8} {'vs impl1':>8}")
    lines = [head, "-" * len(head)] + [_fmt(r) for r in rows]
    lines += [f"skipped {k}: {v}" for k, v in skipped.items()]
    return "\n".join(lines)


def _write(out: str, rows, skipped, device: str) -> None:
    write_results(out, FIELDS, rows, {
        "device": device, "host": platform.node(), "python": sys.version.split()[0],
        "baseline": "MuJoCo C mj_step, one CPU core, same model and controller",
        "xla_flags": os.environ.get("XLA_FLAGS", ""), "skipped": skipped,
        "compile_s": "lower + compile; a cache load when JAX_COMPILATION_CACHE_DIR was warmed "
                     "by --compile-only runs",
        "compilation_cache": os.environ.get("JAX_COMPILATION_CACHE_DIR")})


if __name__ == "__main__":
    sys.exit(main())
