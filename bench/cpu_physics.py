"""CPU cost of MJX physics (push_cube by default): XLA CPU settings and solver settings.

Every row times ``jit(vmap(fn))`` run as one ``lax.scan`` of ``--steps`` control steps with a
fixed random action sequence, after compiling it, and reports ms per batched step, env-steps/s,
compile seconds and ``vs_default`` (speed over the default-XLA row of the same piece and env
count, measured in the same process; ``vs_default_model`` for a model variant: over the default
model with the same XLA setting). ``max_diff`` is the largest |difference| of qpos, qvel and
obs after the same rollout (same reset, same actions) against the default-XLA row, or for a
``model`` variant against the default model under the same XLA setting.

Pieces: ``task.step`` (the full step: 5 physics substeps, observation, reward, NaN guard),
``physics`` (``task.physics_step``: the substeps only), ``mjx.step`` (one physics substep).
XLA variants are per-compile options (``jax.jit(..., compiler_options=...)``), so they are
compared back to back in one process; ``model`` variants change the MJX model or the substep
loop (the solver ones change the physics: they are there to break the cost down). The
reference is MuJoCo's C ``mj_step`` on one core.

    python bench/cpu_physics.py                     # 8 envs, the full table (~20 min, 2 cores)
    python bench/cpu_physics.py --envs 8,128,256 --quick --models ""   # the flag only, by envs

Prints a table and writes it, results.csv and results.json to ``--out`` (results/cpu_physics).
``vs_default`` is blank under ``--quick`` (no default-XLA row to compare with).
"""

from __future__ import annotations

import argparse
import copy
import os
import platform
import time

from benchutil import write_results  # noqa: E402  (bench/ is on sys.path)
from env_throughput import cpu_baseline  # noqa: E402

FIELDS = [
    "piece",
    "xla",
    "model",
    "num_envs",
    "ms_per_step",
    "env_steps_per_s",
    "compile_s",
    "vs_default",
    "vs_default_model",
    "max_diff",
    "loadavg",
]
MODEL_VARIANTS = (
    "unrolled_substeps",
    "iterations=1",
    "ls_iterations=1",
    "jacobian=sparse",
    "cone=pyramidal",
)
XLA_VARIANTS = {
    "default": {"xla_cpu_use_fusion_emitters": True},  # jaxlib's default, explicit
    "no_fusion_emitters": {"xla_cpu_use_fusion_emitters": False},
    "no_fusion_emitters+no_eigen_threads": {
        "xla_cpu_use_fusion_emitters": False,
        "xla_cpu_multi_thread_eigen": False,
    },
}


def _parse():
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--task", default="push_cube")
    ap.add_argument("--envs", default="8")
    ap.add_argument("--steps", type=int, default=20, help="control steps per timed rollout")
    ap.add_argument("--repeats", type=int, default=3, help="timed rollouts per row (best)")
    ap.add_argument(
        "--quick",
        action="store_true",
        help="task.step with the fast XLA setting only (no default-XLA rows), --models each",
    )
    ap.add_argument(
        "--models",
        default=",".join(MODEL_VARIANTS),
        help=f"comma list of model variants, run with the fast XLA setting ({MODEL_VARIANTS})",
    )
    ap.add_argument("--out", default="results/cpu_physics")
    return ap.parse_args()


def _unrolled(task):
    """A copy of ``task`` whose substeps are a Python loop instead of a ``lax.scan``."""
    from mujoco import mjx

    t = copy.copy(task)

    def physics_step(data, ctrl):
        data = data.replace(ctrl=ctrl)
        for _ in range(task.config.n_substeps):
            data = mjx.step(task.mjx_model, data)
        return data

    t.physics_step = physics_step
    return t


def _with_opt(task, **opt):
    """A copy of ``task`` whose MJX model has the given ``mj_model.opt`` fields changed."""
    from mujoco import mjx

    t = copy.copy(task)
    m = copy.copy(task.mj_model)
    for k, v in opt.items():
        setattr(m.opt, k, v)
    t._mj_model, t._mjx_model = m, mjx.put_model(m)
    return t


def _piece_fn(task, piece: str):
    """(state, action) -> state of one control step for ``piece``."""
    from mujoco import mjx

    if piece == "task.step":
        return task.step
    if piece == "physics":
        return lambda s, a: s.replace(pipeline_state=task.physics_step(s.pipeline_state, a[:9]))
    if piece == "mjx.step":
        return lambda s, a: s.replace(pipeline_state=mjx.step(task.mjx_model, s.pipeline_state))
    raise ValueError(f"unknown piece {piece!r}")


def run_row(task, piece: str, n: int, steps: int, options: dict, repeats: int = 3):
    """(ms per batched step, compile s, final state) of ``steps`` scanned batched steps."""
    import jax
    import jax.numpy as jnp

    step = jax.vmap(_piece_fn(task, piece))
    state = jax.jit(jax.vmap(task.reset))(jax.random.split(jax.random.PRNGKey(0), n))
    # ctrl-sized actions for the physics-only pieces: pd targets near the reset pose
    size = task.action_size if piece == "task.step" else max(task.action_size, 9)
    actions = jax.random.uniform(jax.random.PRNGKey(1), (steps, n, size), minval=-1, maxval=1)
    if piece != "task.step":
        actions = state.pipeline_state.ctrl[None, :, :size] + 0.1 * actions

    def rollout(s, acts):
        return jax.lax.scan(lambda c, a: (step(c, a), None), s, acts)[0]

    t = time.perf_counter()
    fn = jax.jit(rollout, compiler_options=options).lower(state, actions).compile()
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    out = jax.block_until_ready(fn(state, actions))
    sec = time.perf_counter() - t
    if sec < 5.0:  # short rollouts: best of `repeats` warm calls (the machine may be shared)
        for _ in range(repeats):
            t = time.perf_counter()
            out = jax.block_until_ready(fn(state, actions))
            sec = min(sec, time.perf_counter() - t)
    ms = sec / steps * 1e3
    if not bool(jnp.all(jnp.isfinite(out.pipeline_state.qpos))):
        raise FloatingPointError(f"{piece}: non-finite qpos after the rollout")
    return ms, compile_s, out


def _diff(a, b) -> float:
    import numpy as np

    pairs = [
        (a.pipeline_state.qpos, b.pipeline_state.qpos),
        (a.pipeline_state.qvel, b.pipeline_state.qvel),
        (a.obs, b.obs),
    ]
    return float(max(np.max(np.abs(np.asarray(x) - np.asarray(y))) for x, y in pairs))


def _plan(args):
    """(piece, xla, model) rows to run; defaults first so every row has its reference."""
    models = [m for m in args.models.split(",") if m]
    unknown = sorted(set(models) - set(MODEL_VARIANTS))
    if unknown:
        raise SystemExit(f"unknown --models {unknown}; valid: {', '.join(MODEL_VARIANTS)}")
    fast = [("task.step", "no_fusion_emitters", m) for m in ["default", *models]]
    if args.quick:
        return fast
    plan = [(p, x, "default") for p in ("task.step", "physics", "mjx.step") for x in XLA_VARIANTS]
    return plan + fast[1:]


def _model(task, name: str):
    import mujoco

    if name == "default":
        return task
    if name == "unrolled_substeps":
        return _unrolled(task)
    if name == "jacobian=sparse":
        return _with_opt(task, jacobian=mujoco.mjtJacobian.mjJAC_SPARSE)
    if name == "cone=pyramidal":
        return _with_opt(task, cone=mujoco.mjtCone.mjCONE_PYRAMIDAL)
    key, value = name.split("=")
    return _with_opt(task, **{key: int(value)})


def _table(rows) -> str:
    """Markdown table of ``rows`` (every column of ``FIELDS``)."""
    lines = ["| " + " | ".join(FIELDS) + " |", "|" + "---|" * len(FIELDS)]
    lines += ["| " + " | ".join(str(r.get(k, "")) for k in FIELDS) + " |" for r in rows]
    return "\n".join(lines)


def main() -> int:
    """Run the rows, print the table and write results/cpu_physics."""
    args = _parse()
    import jax

    import rzjax.tasks as tasks

    jax.config.update("jax_enable_compilation_cache", False)  # compile_s: a real compile
    if jax.default_backend() != "cpu":
        print(f"note: default backend is {jax.default_backend()}, this benchmark is for CPU")
    task = tasks.make(args.task)
    envs = [int(x) for x in args.envs.split(",")]
    cpu = cpu_baseline(task, 400)
    header = (
        f"{args.task}, {args.steps} scanned steps; MuJoCo C mj_step, one core: {cpu:,.0f} "
        f"env-steps/s ({task.config.n_substeps} substeps each); "
        f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}; jax {jax.__version__}; "
        f"load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores, {time.strftime('%Y-%m-%d')}"
    )
    print(header, flush=True)
    rows, ref = [], {}
    for n in envs:
        for piece, xla, model in _plan(args):
            ms, comp, out = run_row(
                _model(task, model), piece, n, args.steps, XLA_VARIANTS[xla], args.repeats
            )
            row = {
                "piece": piece,
                "xla": xla,
                "model": model,
                "num_envs": n,
                "ms_per_step": round(ms, 3),
                "env_steps_per_s": round(n / ms * 1e3, 1),
                "compile_s": round(comp, 1),
                "loadavg": round(os.getloadavg()[0], 1),
            }
            if model == "default":
                if xla == "default":  # the baseline: jaxlib's default XLA, default model
                    ref[(piece, n)] = (ms, out)
                ref[(piece, n, xla)] = (ms, out)
            if (piece, n) in ref:
                row["vs_default"] = round(ref[(piece, n)][0] / ms, 1)
            # against the default model (same XLA setting), else the default-XLA row
            base = ref.get((piece, n, xla)) if model != "default" else ref.get((piece, n))
            if base is not None:
                row["max_diff"] = f"{_diff(out, base[1]):.2g}"
                if model != "default":
                    row["vs_default_model"] = round(base[0] / ms, 2)
            rows.append(row)
            print("  ".join(f"{k}={row.get(k, '')}" for k in FIELDS), flush=True)
            meta = {
                "task": args.task,
                "steps": args.steps,
                "cpu_env_steps_per_s": cpu,
                "device": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
                "xla_flags": os.environ.get("XLA_FLAGS", ""),
                "jax": jax.__version__,
                "date": time.strftime("%Y-%m-%d"),
            }
            write_results(args.out, FIELDS, rows, meta)
    table = _table(rows)
    print(table)
    with open(os.path.join(args.out, "table.md"), "w") as f:
        f.write(f"{header}\n\n{table}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
