"""Live episodes: successful oracle rollouts in MJX, keyframes chosen in-graph by progress.

One ``lax.scan`` runs the oracle for the whole episode. Instead of stacking every step's
``mjx.Data`` (hundreds of MB for 20 seeds), the scan carries one ``Data`` slot per completion
stage and overwrites it only at the step that first satisfies that stage's rule:

* stage 0    -> the first frame (the state after ``reset``);
* 0 < s < 1  -> the first frame whose progress >= s;
* stage 1    -> the first frame that is successful (``metrics['success']`` > 0) *and* has
  progress >= 1 - ``END_TOL``; a task's success region can start well below progress 1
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

``collect_episodes`` rolls seeds out (one vmapped jit per task) until enough succeed, caching
each episode's frames under ``<out>/cache``; ``regenerate`` rolls the paper episodes out and
writes the stored file that ``episodes.stored_episodes`` renders.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from rzjax.completion import episodes as ep_
from rzjax.completion import paper
from rzjax.completion.episodes import CACHE_VERSION, END_TOL, Episode, TaskHandle

__all__ = ["NoSuccessError", "RolloutResult", "collect_episodes", "make_rollout", "regenerate"]


class NoSuccessError(RuntimeError):
    """Too few oracle rollouts of a task succeeded."""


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
    """Per-stage ``where`` over pytrees whose ``old`` leaves have a leading stage axis (``new``
    leaves have it too, or broadcast against it)."""

    def leaf(n, o):
        return jnp.where(mask.reshape(mask.shape + (1,) * (o.ndim - 1)), n, o)

    return jax.tree_util.tree_map(leaf, new, old)


def _where(pred: jax.Array, new: Any, old: Any) -> Any:
    return jax.tree_util.tree_map(lambda n, o: jnp.where(pred, n, o), new, old)


def make_rollout(env: Any, oracle: Any, stages: Sequence[float],
                 n_steps: int) -> Callable[[jax.Array], RolloutResult]:
    """Build a pure ``rng -> RolloutResult`` running ``oracle`` on ``env`` for ``n_steps``.

    ``stages`` must be sorted, start at 0 and end at 1 (values are completion fractions).
    ``env`` follows the rzjax task contract (``reset``, ``step``, ``progress``,
    ``metrics['success']`` and ``metrics['nan']``); ``oracle`` has pure ``init``/``act``.
    Intermediate keyframes are refined to physics-substep resolution when the env has an
    ``mjx_model`` and ``config.n_substeps > 1``.
    """
    st = np.asarray(stages, dtype=np.float32)
    if st.ndim != 1 or st.size < 2 or st[0] != 0.0 or st[-1] != 1.0 or np.any(np.diff(st) <= 0):
        raise ValueError(f"stages must strictly increase from 0 to 1, got {list(stages)}")
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")
    cfg = getattr(env, "config", None)
    refine = hasattr(env, "mjx_model") and getattr(cfg, "n_substeps", 1) > 1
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
            hit_end = jnp.zeros(n_stages, bool).at[-1].set(succ & (p >= 1.0 - END_TOL))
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
            mask = is_mid & found & (kstep > 0)
            slots, kstep, kprog, refined = _refine(env, c["state"], c["before"], slots, kstep,
                                                   kprog, thresholds, mask, progress_of)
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
    slots = _select(use, pick, slots)
    kstep = jnp.where(use, kstep - 1.0 + frac, kstep)
    kprog = jnp.where(use, p, kprog)
    return slots, kstep, kprog, use


# What a frame-cache file keeps of an episode: all but its states.
_CACHED = ("task", "seed", "goal", "camera", "success", "success_step", *ep_.EPISODE_ARRAYS)


def _cache_path(cache_dir: Path, handle: TaskHandle, seed: int, stages: np.ndarray, hw) -> Path:
    """``<cache_dir>/<task>_seed<seed>_<digest>.npz``: one live episode's frames, keyed by the
    task's config and code, the episode length, the stages and the resolution."""
    key = (CACHE_VERSION, handle.config_repr, handle.n_steps, stages.round(6).tolist(), hw)
    digest = hashlib.sha1(repr(key).encode()).hexdigest()[:10]
    return Path(cache_dir) / f"{handle.name}_seed{seed}_{digest}.npz"


def _states(data: Any) -> dict[str, np.ndarray] | None:
    """The stored-state fields of a [K, ...] ``mjx.Data`` (None for a non-MJX env's data)."""
    fields = ep_.STATE_FIELDS + ep_.POSE_FIELDS
    if not all(hasattr(data, f) for f in fields):
        return None
    return {f: np.asarray(getattr(data, f)) for f in fields}


def _roll(handle: TaskHandle, rollout: Callable, frames: Callable, seeds: Sequence[int],
          stages: np.ndarray, pad_to: int) -> list[Episode]:
    """Roll out ``seeds`` in one vmapped jit (padded to ``pad_to``: one compiled shape)."""
    padded = list(seeds) + [seeds[-1]] * max(0, pad_to - len(seeds))
    res = rollout(jax.vmap(jax.random.PRNGKey)(np.asarray(padded, dtype=np.uint32)))
    out = []
    for i, seed in enumerate(seeds):
        data_i = jax.tree_util.tree_map(lambda x, i=i: x[i], res.keyframe_data)
        out.append(Episode(
            task=handle.name, seed=int(seed), goal=handle.goal, camera=handle.camera,
            stages=stages.astype(np.float64), frames=frames(data_i),
            progress=np.asarray(res.keyframe_progress[i]), steps=np.asarray(res.keyframe_step[i]),
            reached=np.asarray(res.reached[i]), trace=np.asarray(res.progress[i]),
            success=bool(res.success[i]), success_step=int(res.success_step[i]),
            states=_states(data_i),
        ))
    return out


def collect_episodes(
    handle: TaskHandle,
    n_valid: int,
    stages: Sequence[float],
    *,
    cache_dir: Path | None,
    hw: tuple[int, int] = (224, 224),
    first_seed: int = 0,
    max_attempts: int | None = None,
    batch: int | None = None,
    log: Callable[[str], None] = print,
) -> tuple[list[Episode], list[Episode]]:
    """The first ``n_valid`` successful episodes over seeds ``first_seed, first_seed+1, ...``.

    Returns ``(valid, rejected)``. Episodes are cached per task+seed under ``cache_dir`` so a
    rerun (e.g. with another CLIP model) skips physics and rendering. Raises
    ``NoSuccessError`` if fewer than ``n_valid`` of ``max_attempts`` seeds (default
    ``2 * n_valid``, at least ``n_valid + 2``) succeed. Seeds are rolled ``batch`` (default
    ``n_valid``) at a time in one vmapped, compiled rollout.
    """
    st = np.asarray(sorted(set(float(s) for s in stages)), dtype=np.float64)
    batch = batch or n_valid  # every round rolls this many seeds, so XLA compiles one shape
    max_attempts = max_attempts if max_attempts is not None else max(2 * n_valid, n_valid + 2)
    valid: list[Episode] = []
    rejected: list[Episode] = []
    seed = first_seed
    # Built once per call: jax.jit caches on function identity, so rebuilding the closures every
    # round would recompile the whole MJX rollout (minutes on CPU) for each batch of seeds.
    compiled = None
    while len(valid) < n_valid:
        if seed - first_seed >= max_attempts:
            raise NoSuccessError(
                f"{handle.name}: only {len(valid)} of {max_attempts} oracle rollouts (seeds "
                f"{first_seed}..{seed - 1}) succeeded, {n_valid} needed; rejected seeds: "
                f"{[e.seed for e in rejected]} (max progress "
                f"{[round(float(e.trace.max()), 3) for e in rejected]})"
            )
        want = min(batch, first_seed + max_attempts - seed)
        seeds = list(range(seed, seed + want))
        seed += want
        cached, missing = {}, []
        for s in seeds:
            path = _cache_path(cache_dir, handle, s, st, hw) if cache_dir else None
            if path is not None and path.is_file():
                cached[s] = Episode.from_arrays(ep_.read_npz(path))
            else:
                missing.append(s)
        if missing:
            t0 = time.perf_counter()
            if compiled is None:
                run = make_rollout(handle.env, handle.oracle, st, handle.n_steps)
                compiled = jax.jit(jax.vmap(run)), ep_.renderer(handle)
            for e in _roll(handle, *compiled, missing, st, pad_to=batch):
                cached[e.seed] = e
                if cache_dir is not None:
                    path = _cache_path(cache_dir, handle, e.seed, st, hw)
                    ep_.write_npz(path, {k: getattr(e, k) for k in _CACHED})
            log(f"  {handle.name}: rolled out seeds {missing} in {time.perf_counter() - t0:.1f}s")
        for s in seeds:
            (valid if cached[s].valid else rejected).append(cached[s])
    return valid[:n_valid], rejected


def regenerate(
    path: Path | None = None,
    tasks: Sequence[str] = paper.TASK_ORDER,
    *,
    write: bool = True,
    log: Callable[[str], None] = print,
) -> dict[str, dict]:
    """Roll the paper episodes out live and (``write``) store their keyframe states.

    Checks that rendering the stored states reproduces the rollout's frames exactly, and logs
    per task whether the new states differ from those already stored (``episodes.compare``).
    """
    path = Path(path or ep_.default_store_path())
    entries = {}
    for name in tasks:
        handle = ep_.default_task_loader(name)
        n = paper.episodes_per_task([name])[name]
        valid, rejected = collect_episodes(handle, n, paper.PAPER_STAGES, cache_dir=None, log=log)
        frames = ep_.renderer(handle)
        for e in valid:
            if not np.array_equal(frames(ep_.keyframe_data(handle.env, e.states)), e.frames):
                raise RuntimeError(
                    f"{name} seed {e.seed}: frames rendered from the stored fields differ from "
                    f"the rollout's; episodes.POSE_FIELDS misses a field render_fn reads"
                )
        entries[name] = dict(
            fingerprint=ep_.paper_fingerprint(handle),
            rejected=[e.seed for e in rejected],
            episodes=[{**{k: getattr(e, k) for k in ep_.STORED_FIELDS}, "states": e.states}
                      for e in valid],
        )
        log(f"{name}: seeds {[e.seed for e in valid]}, {ep_.compare(path, name, entries[name])}")
    if write:
        ep_.write_store(path, entries)
        log(f"wrote {path}")
    return entries
