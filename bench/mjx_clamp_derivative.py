"""Where MJX's JAX solver leaves C MuJoCo: the implicitfast actuator derivative at a force clamp.

C MuJoCo and MuJoCo Warp drop an actuator's velocity derivative from ``qDeriv`` while its force
sits at its ``forcerange`` bound (the clamped force no longer depends on velocity); mujoco-mjx
3.17's JAX ``deriv_smooth_vel`` keeps it. On push_cube (Panda, position actuators with kv,
±100 N·m clamps) batched control steps then move the arm up to ~0.1 rad away from C MuJoCo
replaying the same state and control. This script measures the arm's worst |JAX − C| over a
short batched rollout, once with MJX as shipped and once with the derivative masked at the
clamp (the C rule), in one run on one machine:

    python bench/mjx_clamp_derivative.py            # ~10 min on a 2-core CPU (two compilations)

Writes results/mjx_clamp_derivative/results.json and prints a table.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np


def _masked_deriv(original):
    """``deriv_smooth_vel`` with clamped actuators' velocity terms removed (C MuJoCo's rule)."""
    import jax
    import jax.numpy as jp
    from mujoco.mjx._src.types import BiasType, DisableBit, DynType, GainType

    def deriv(m, d):
        if m.opt.disableflags & DisableBit.ACTUATION:
            return original(m, d)
        bias_vel = m.actuator_biasprm[:, 2] * (m.actuator_biastype == BiasType.AFFINE)
        gain_vel = m.actuator_gainprm[:, 2] * (m.actuator_gaintype == GainType.AFFINE)
        ctrl = d.ctrl.at[m.actuator_dyntype != DynType.NONE].set(d.act)
        f, lo, hi = d.actuator_force, m.actuator_forcerange[:, 0], m.actuator_forcerange[:, 1]
        clamped = m.actuator_forcelimited & ((f <= lo) | (f >= hi))
        vel = jp.where(clamped, 0.0, bias_vel + gain_vel * ctrl)
        qderiv = d._impl.actuator_moment.T @ jax.vmap(jp.multiply)(d._impl.actuator_moment, vel)
        if not m.opt.disableflags & DisableBit.DAMPER:
            qderiv -= jp.diag(m.dof_damping)
            if m.ntendon:
                qderiv -= d._impl.ten_J.T @ jp.diag(m.tendon_damping) @ d._impl.ten_J
        return qderiv

    return deriv


def arm_gap(task: str, masked: bool, steps: int, envs: int) -> float:
    """Worst |qpos_JAX − qpos_C| of the arm's joints over ``steps`` batched control steps."""
    import jax
    import mujoco
    from mujoco.mjx._src import derivative

    import rzjax.tasks as tasks

    original = derivative.deriv_smooth_vel
    if masked:
        derivative.deriv_smooth_vel = _masked_deriv(original)
    try:
        env = tasks.make(task)
        keys = jax.random.split(jax.random.PRNGKey(0), envs)
        actions = jax.random.uniform(jax.random.PRNGKey(1), (steps, envs, env.action_size),
                                     minval=-1.0, maxval=1.0)

        def roll(keys):
            states = [jax.vmap(env.reset)(keys)]
            for a in actions:
                states.append(jax.vmap(env.step)(states[-1], a))
            return [(s.pipeline_state.qpos, s.pipeline_state.qvel, s.pipeline_state.ctrl)
                    for s in states]

        states = jax.device_get(jax.jit(roll)(keys))
    finally:
        derivative.deriv_smooth_vel = original
    m, d = env.mj_model, mujoco.MjData(env.mj_model)
    worst = 0.0
    for (qpos, qvel, _), (qpos1, _, ctrl1) in zip(states, states[1:], strict=False):
        for i in range(envs):
            d.qpos[:], d.qvel[:], d.ctrl[:] = qpos[i], qvel[i], ctrl1[i]
            for _ in range(env.config.n_substeps):
                mujoco.mj_step(m, d)
            worst = max(worst, float(np.abs(qpos1[i][:9] - d.qpos[:9]).max()))
    return worst


def main() -> None:
    """Measure both rows and write the results."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="push_cube")
    ap.add_argument("--steps", type=int, default=3, help="control steps (unrolled)")
    ap.add_argument("--envs", type=int, default=2)
    ap.add_argument("--out", default="results/mjx_clamp_derivative")
    args = ap.parse_args()
    from rzjax import xla_cpu
    from rzjax.atomic import write_text

    xla_cpu.configure()
    rows = [{"task": args.task, "deriv": name, "arm_max_abs_rad": arm_gap(args.task, masked,
                                                                           args.steps, args.envs)}
            for name, masked in (("mjx 3.17 as shipped", False), ("masked at the clamp", True))]
    print(f"{'task':<12} {'implicitfast actuator derivative':<34} max |JAX - C| (arm, rad)")
    for r in rows:
        print(f"{r['task']:<12} {r['deriv']:<34} {r['arm_max_abs_rad']:.2e}")
    ratio = rows[0]["arm_max_abs_rad"] / max(rows[1]["arm_max_abs_rad"], 1e-12)
    print(f"as shipped / masked: {ratio:.3g}x")
    os.makedirs(args.out, exist_ok=True)
    write_text(os.path.join(args.out, "results.json"), json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
