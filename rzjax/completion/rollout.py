"""Successful oracle rollouts in MJX with in-graph keyframe selection by the task's progress.

One ``lax.scan`` runs the oracle for the whole episode. Instead of stacking every step's
``mjx.Data`` (hundreds of MB for 20 seeds), the scan carries one ``Data`` slot per completion
stage and overwrites it only at the step that first satisfies that stage's rule:

* stage 0    -> the first frame (the state after ``reset``);
* 0 < s < 1  -> the first frame whose progress >= s;
* stage 1    -> the first frame with ``metrics['success']`` > 0, else the frame of maximum
  progress (the rollout is then flagged unsuccessful and the benchmark skips it).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["RolloutResult", "make_rollout", "render_keyframes"]


class RolloutResult(NamedTuple):
    """Output of one rollout (leading seed axis when vmapped)."""

    keyframe_data: Any  # mjx.Data pytree with a leading stage axis [K, ...]
    keyframe_step: jax.Array  # int32[K]: control step of each keyframe (0 = after reset)
    keyframe_progress: jax.Array  # float32[K]
    reached: jax.Array  # bool[K]: the stage's rule was met (stage 1: success seen)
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


def make_rollout(
    env: Any, oracle: Any, stages: Sequence[float], n_steps: int
) -> Callable[[jax.Array], RolloutResult]:
    """Build a pure ``rng -> RolloutResult`` running ``oracle`` on ``env`` for ``n_steps``.

    ``stages`` must be sorted, start at 0 and end at 1 (values are completion fractions).
    ``env`` follows the rzjax task contract (``reset``, ``step``, ``progress``,
    ``metrics['success']`` and ``metrics['nan']``); ``oracle`` has pure ``init``/``act``.
    """
    st = np.asarray(stages, dtype=np.float32)
    if st.ndim != 1 or st.size < 2 or st[0] != 0.0 or st[-1] != 1.0 or np.any(np.diff(st) <= 0):
        raise ValueError(f"stages must strictly increase from 0 to 1, got {list(stages)}")
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")
    thresholds = jnp.asarray(st)
    is_mid = jnp.asarray((st > 0) & (st < 1))
    n_stages = int(st.size)

    def run(rng: jax.Array) -> RolloutResult:
        state = env.reset(rng)
        ostate = oracle.init(state)
        p0 = env.progress(state).astype(jnp.float32)
        data0 = state.pipeline_state
        slots = jax.tree_util.tree_map(
            lambda x: jnp.broadcast_to(x[None], (n_stages,) + x.shape), data0
        )
        found = jnp.zeros(n_stages, bool).at[0].set(True)
        # A reset that already satisfies a mid stage (e.g. progress > 0 at start) counts at step 0.
        first_mid = is_mid & (p0 >= thresholds)
        found = found | first_mid
        kstep = jnp.zeros(n_stages, jnp.int32)
        kprog = jnp.full(n_stages, p0)
        best = (p0, data0, jnp.int32(0))
        carry0 = (state, ostate, slots, found, kstep, kprog, best, jnp.int32(-1), jnp.bool_(False))

        def body(carry, t):
            state, ostate, slots, found, kstep, kprog, best, s_step, bad = carry
            action, ostate = oracle.act(ostate, state)
            state = env.step(state, action)
            p = env.progress(state).astype(jnp.float32)
            succ = state.metrics["success"] > 0
            bad = bad | (state.metrics["nan"] > 0)
            data = state.pipeline_state
            hit_mid = is_mid & (p >= thresholds)
            hit_end = jnp.zeros(n_stages, bool).at[-1].set(succ & (s_step < 0))
            take = (hit_mid | hit_end) & ~found
            slots = _select(take, data, slots)
            kstep = jnp.where(take, t, kstep)
            kprog = jnp.where(take, p, kprog)
            found = found | take
            s_step = jnp.where(succ & (s_step < 0), t, s_step)
            better = p > best[0]
            best = jax.tree_util.tree_map(lambda n, o: jnp.where(better, n, o), (p, data, t), best)
            return (state, ostate, slots, found, kstep, kprog, best, s_step, bad), p

        steps = jnp.arange(1, n_steps + 1, dtype=jnp.int32)
        carry, trace = jax.lax.scan(body, carry0, steps)
        _, _, slots, found, kstep, kprog, best, s_step, bad = carry
        success = (s_step >= 0) & ~bad
        # Without success the 100 % slot falls back to the frame of maximum progress.
        use_best = ~found[-1]
        last = jnp.zeros(n_stages, bool).at[-1].set(use_best)
        slots = _select(last, best[1], slots)
        kstep = jnp.where(last, best[2], kstep)
        kprog = jnp.where(last, best[0], kprog)
        return RolloutResult(
            keyframe_data=slots,
            keyframe_step=kstep,
            keyframe_progress=kprog,
            reached=found,
            progress=jnp.concatenate([p0[None], trace]),
            success=success,
            success_step=s_step,
            nan=bad,
        )

    return run


def render_keyframes(render_fn: Callable[[Any], jax.Array], keyframe_data: Any) -> jax.Array:
    """Render a [K, ...] stack of ``mjx.Data`` with a pure per-frame ``render_fn``."""
    return jax.vmap(render_fn)(keyframe_data)
