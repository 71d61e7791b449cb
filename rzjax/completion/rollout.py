"""Successful oracle rollouts in MJX with in-graph keyframe selection by the task's progress.

One ``lax.scan`` runs the oracle for the whole episode. Instead of stacking every step's
``mjx.Data`` (hundreds of MB for 20 seeds), the scan carries one ``Data`` slot per completion
stage and overwrites it only at the step that first satisfies that stage's rule:

* stage 0    -> the first frame (the state after ``reset``);
* 0 < s < 1  -> the first frame whose progress >= s;
* stage 1    -> the first frame that is successful (``metrics['success']`` > 0) *and* has
  progress >= 1 - ``end_tol``; a task's success region can start well below progress 1
  (PushCube succeeds at progress 0.5), and "100 %" should mean completed, not just admitted.
  If no such frame exists, the successful frame of maximum progress; if the rollout never
  succeeds, the frame of maximum progress (the benchmark then rejects the rollout).

Sub-step refinement: at 20 Hz a pushed cube can jump 10+ progress points per control step, so
for the intermediate stages the control step that crossed the threshold is replayed physics
substep by physics substep (``mjx.step`` with that step's held ``ctrl``, which is exactly what
``MjxTask.physics_step`` does) and the first *substep* state with progress >= s is kept. The
replay is checked in-graph against the recorded step (``qpos``/``qvel`` must match); where it
does not match (a task that edits ``Data`` outside ``physics_step``) the control-step frame is
kept and ``refined`` says so.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["END_TOL", "RolloutResult", "make_rollout", "render_keyframes"]

END_TOL = 0.03  # the 100 % keyframe needs progress >= 1 - END_TOL (and success)


class RolloutResult(NamedTuple):
    """Output of one rollout (leading seed axis when vmapped)."""

    keyframe_data: Any  # mjx.Data pytree with a leading stage axis [K, ...]
    keyframe_step: jax.Array  # float32[K]: control step of each keyframe (fraction = substep)
    keyframe_progress: jax.Array  # float32[K]
    reached: jax.Array  # bool[K]: the stage's rule was met (stage 1: success & progress ~ 1)
    refined: jax.Array  # bool[K]: keyframe taken at physics-substep resolution
    progress: jax.Array  # float32[T+1] progress trace including the reset frame
    success: jax.Array  # bool: success at some step
    success_step: jax.Array  # int32: first success step, -1 if none
    nan: jax.Array  # bool: physics went non-finite at some step


def _select(mask: jax.Array, new: Any, old: Any) -> Any:
    """Per-stage ``where`` over a pytree whose leaves have a leading stage axis."""

    def leaf(n, o):
        m = mask.reshape(mask.shape + (1,) * (o.ndim - 1))
        return jnp.where(m, n[None], o)

    return jax.tree_util.tree_map(leaf, new, old)


def _where(pred: jax.Array, new: Any, old: Any) -> Any:
    return jax.tree_util.tree_map(lambda n, o: jnp.where(pred, n, o), new, old)


def _can_substep(env: Any) -> bool:
    cfg = getattr(env, "config", None)
    return hasattr(env, "mjx_model") and getattr(cfg, "n_substeps", 1) > 1


def make_rollout(
    env: Any,
    oracle: Any,
    stages: Sequence[float],
    n_steps: int,
    end_tol: float = END_TOL,
    substeps: bool | None = None,
) -> Callable[[jax.Array], RolloutResult]:
    """Build a pure ``rng -> RolloutResult`` running ``oracle`` on ``env`` for ``n_steps``.

    ``stages`` must be sorted, start at 0 and end at 1 (values are completion fractions).
    ``env`` follows the rzjax task contract (``reset``, ``step``, ``progress``,
    ``metrics['success']`` and ``metrics['nan']``); ``oracle`` has pure ``init``/``act``.
    ``substeps`` (default: when the env has an ``mjx_model`` and ``config.n_substeps > 1``)
    refines intermediate keyframes to physics-substep resolution.
    """
    st = np.asarray(stages, dtype=np.float32)
    if st.ndim != 1 or st.size < 2 or st[0] != 0.0 or st[-1] != 1.0 or np.any(np.diff(st) <= 0):
        raise ValueError(f"stages must strictly increase from 0 to 1, got {list(stages)}")
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")
    if not 0.0 <= end_tol < 1.0:
        raise ValueError(f"end_tol must be in [0, 1), got {end_tol}")
    refine = _can_substep(env) if substeps is None else bool(substeps)
    if refine and not _can_substep(env):
        raise ValueError("substeps=True needs an env with mjx_model and config.n_substeps > 1")
    thresholds = jnp.asarray(st)
    is_mid = jnp.asarray((st > 0) & (st < 1))
    n_stages = int(st.size)

    def progress_of(state, data):
        return env.progress(state.replace(pipeline_state=data)).astype(jnp.float32)

    def run(rng: jax.Array) -> RolloutResult:
        state = env.reset(rng)
        ostate = oracle.init(state)
        p0 = env.progress(state).astype(jnp.float32)
        data0 = state.pipeline_state
        stack = lambda x: jnp.broadcast_to(x[None], (n_stages,) + x.shape)
        # A reset that already satisfies a mid stage counts at step 0.
        found0 = jnp.zeros(n_stages, bool).at[0].set(True) | (is_mid & (p0 >= thresholds))
        c0 = dict(
            state=state,
            ostate=ostate,
            prev=data0,  # data before the current step (for sub-step replay)
            slots=jax.tree_util.tree_map(stack, data0),
            before=jax.tree_util.tree_map(stack, data0),  # data one step before each slot
            found=found0,
            kstep=jnp.zeros(n_stages, jnp.int32),
            kprog=jnp.full(n_stages, p0),
            best=(p0, data0, jnp.int32(0)),  # max progress over all frames
            best_s=(jnp.float32(-1.0), data0, jnp.int32(0)),  # ... over successful frames
            s_step=jnp.int32(-1),
            bad=jnp.bool_(False),
        )

        def body(c, t):
            action, ostate = oracle.act(c["ostate"], c["state"])
            state = env.step(c["state"], action)
            p = env.progress(state).astype(jnp.float32)
            succ = state.metrics["success"] > 0
            data = state.pipeline_state
            hit_end = jnp.zeros(n_stages, bool).at[-1].set(succ & (p >= 1.0 - end_tol))
            take = ((is_mid & (p >= thresholds)) | hit_end) & ~c["found"]
            best, best_s = c["best"], c["best_s"]
            c = dict(
                state=state,
                ostate=ostate,
                prev=data,
                slots=_select(take, data, c["slots"]),
                before=_select(take, c["prev"], c["before"]),
                found=c["found"] | take,
                kstep=jnp.where(take, t, c["kstep"]),
                kprog=jnp.where(take, p, c["kprog"]),
                best=_where(p > best[0], (p, data, t), best),
                best_s=_where(succ & (p > best_s[0]), (p, data, t), best_s),
                s_step=jnp.where(succ & (c["s_step"] < 0), t, c["s_step"]),
                bad=c["bad"] | (state.metrics["nan"] > 0),
            )
            return c, p

        steps = jnp.arange(1, n_steps + 1, dtype=jnp.int32)
        c, trace = jax.lax.scan(body, c0, steps)
        found, slots = c["found"], c["slots"]
        kstep, kprog = c["kstep"].astype(jnp.float32), c["kprog"]
        # Fallbacks of the 100 % slot: the best successful frame, else the best frame overall.
        fb = _where(c["s_step"] >= 0, c["best_s"], c["best"])
        last = jnp.zeros(n_stages, bool).at[-1].set(~found[-1])
        slots = _select(last, fb[1], slots)
        kstep = jnp.where(last, fb[2].astype(jnp.float32), kstep)
        kprog = jnp.where(last, fb[0], kprog)
        refined = jnp.zeros(n_stages, bool)
        if refine:
            slots, kstep, kprog, refined = _refine(
                env,
                c["state"],
                c["before"],
                slots,
                kstep,
                kprog,
                thresholds,
                is_mid & found & (kstep > 0),
                progress_of,
            )
        return RolloutResult(
            keyframe_data=slots,
            keyframe_step=kstep,
            keyframe_progress=kprog,
            reached=found,
            refined=refined,
            progress=jnp.concatenate([p0[None], trace]),
            success=(c["s_step"] >= 0) & ~c["bad"],
            success_step=c["s_step"],
            nan=c["bad"],
        )

    return run


def _refine(env, state, before, slots, kstep, kprog, thresholds, mask, progress_of):
    """Replace masked slots by the first physics substep whose progress crosses the threshold."""
    from mujoco import mjx  # local: only MJX tasks get here

    n_sub = int(env.config.n_substeps)

    def one(d_before, d_after, thr):
        def sub(d, _):
            d = mjx.step(env.mjx_model, d.replace(ctrl=d_after.ctrl))
            return d, d

        _, ds = jax.lax.scan(sub, d_before, None, length=n_sub)
        p = jax.vmap(lambda d: progress_of(state, d))(ds)
        last = jax.tree_util.tree_map(lambda x: x[-1], ds)
        same = jnp.allclose(last.qpos, d_after.qpos, atol=1e-5) & jnp.allclose(
            last.qvel, d_after.qvel, atol=1e-4
        )
        hit = p >= thr
        j = jnp.where(hit.any(), jnp.argmax(hit), n_sub - 1)
        pick = jax.tree_util.tree_map(lambda x: x[j], ds)
        return pick, p[j], (j + 1).astype(jnp.float32) / n_sub, same

    pick, p, frac, same = jax.vmap(one)(before, slots, thresholds)
    use = mask & same
    slots = _select_batched(use, pick, slots)
    kstep = jnp.where(use, kstep - 1.0 + frac, kstep)
    kprog = jnp.where(use, p, kprog)
    return slots, kstep, kprog, use


def _select_batched(mask: jax.Array, new: Any, old: Any) -> Any:
    """Per-stage ``where`` where both pytrees carry the leading stage axis."""

    def leaf(n, o):
        return jnp.where(mask.reshape(mask.shape + (1,) * (o.ndim - 1)), n, o)

    return jax.tree_util.tree_map(leaf, new, old)


def render_keyframes(render_fn: Callable[[Any], jax.Array], keyframe_data: Any) -> jax.Array:
    """Render a [K, ...] stack of ``mjx.Data`` with a pure per-frame ``render_fn``."""
    # lax.map, not vmap: the same frames (bit for bit), and XLA compiles the renderer for one
    # frame, ~1.5x faster on a CPU (the renderer's compile dominates the stored-episode path).
    return jax.lax.map(render_fn, keyframe_data)
