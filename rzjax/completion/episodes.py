"""Benchmark episodes: keyframes of successful oracle rollouts, live or from the stored states.

Live: ``collect_episodes`` rolls the task's oracle out in MJX (``rollout.make_rollout``, one
vmapped jit per task) and renders the keyframes; minutes of XLA compile on a CPU, cached per
task+seed under ``<out>/cache``. Stored: ``stored_episodes`` renders the paper episodes from the
keyframe states shipped with rzjax (``episode_store``), seconds on a CPU. The stored file is
made by ``regenerate`` (``python -m rzjax.completion.episodes_cli --regenerate``), which rolls
them out live.
"""

from __future__ import annotations

import dataclasses
import hashlib
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import jax
import numpy as np

from rzjax.completion import episode_store as store
from rzjax.completion import paper
from rzjax.completion.rollout import END_TOL, make_rollout, render_keyframes

__all__ = [
    "CACHE_VERSION",
    "Episode",
    "NoSuccessError",
    "TaskHandle",
    "collect_episodes",
    "default_task_loader",
    "paper_fingerprint",
    "regenerate",
    "stored_episodes",
    "task_fingerprint",
]

CACHE_VERSION = "v1"  # bump when rollout/keyframe semantics change (invalidates both caches)


class NoSuccessError(RuntimeError):
    """Too few oracle rollouts of a task succeeded."""


@dataclasses.dataclass(frozen=True)
class TaskHandle:
    """What the benchmark needs of one task: the env, its oracle and a pure renderer."""

    name: str
    env: Any
    oracle: Any
    render_fn: Callable[[Any], jax.Array]
    goal: str
    camera: str
    n_steps: int
    config_repr: str  # part of the frame-cache key, so a changed task config or code re-rolls
    fingerprint: str | None = None  # model + config digest; None: no stored episodes apply


def default_task_loader(name: str, height: int = 224, width: int = 224) -> TaskHandle:
    """Build ``rzjax.tasks.make(name)``, its oracle and its camera renderer."""
    import rzjax.tasks as tasks
    from rzjax.tasks.base import oracle

    env = tasks.make(name)
    orc = oracle(env)
    n_steps = int(env.episode_length)
    return TaskHandle(
        name=name,
        env=env,
        oracle=orc,
        render_fn=env.render_fn(height, width),
        goal=env.goal,
        camera=env.camera,
        n_steps=n_steps,
        config_repr=f"{env.config!r} code {store.code_digest(*type(env).__mro__, orc.act)}",
        fingerprint=task_fingerprint(name, env),
    )


def task_fingerprint(name: str, env: Any) -> str:
    """Digest of what a task's stored episodes depend on that can be read without running it:
    the compiled MuJoCo model, the config, the goal, the camera and the episode length.

    Source code is left out on purpose: a refactor that keeps the model and config keeps the
    stored states (the tests check them against the task's progress and a fresh rollout).
    """
    parts = (name, env.goal, env.camera, _model_config_repr(env.config), int(env.episode_length))
    key = repr((*parts, store.model_digest(env.mj_model)))
    return hashlib.sha1(key.encode()).hexdigest()[:16]


def _model_config_repr(config: Any) -> str:
    """``repr(config)`` without the physics-backend fields (``impl``, ``warp_max_envs``).

    Stored states are replayed (rendered), never re-simulated, so the backend a task would
    step with does not change which stored episodes apply to it.
    """
    if not dataclasses.is_dataclass(config):
        return repr(config)
    items = ", ".join(
        f"{f.name}={getattr(config, f.name)!r}"
        for f in dataclasses.fields(config)
        if f.repr and f.name not in ("impl", "warp_max_envs")
    )
    return f"{type(config).__qualname__}({items})"


def paper_fingerprint(handle: TaskHandle) -> str:
    """What stored paper episodes of ``handle`` must match: the task and the keyframe rules."""
    if handle.fingerprint is None:
        raise store.MissingEpisodesError(
            f"task {handle.name!r} has no fingerprint (a custom TaskHandle), so no stored "
            "episodes apply; roll its episodes out live (BenchConfig(paper_episodes='rollout'))"
        )
    return stored_fingerprint(handle.fingerprint)


def stored_fingerprint(task_fp: str) -> str:
    """The paper episodes' fingerprint of a task with ``task_fingerprint`` ``task_fp``."""
    key = repr((CACHE_VERSION, task_fp, paper.PAPER_STAGES, END_TOL))
    return hashlib.sha1(key.encode()).hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class Episode:
    """Keyframes of one rollout at nominal completion ``stages`` (host arrays)."""

    task: str
    seed: int
    goal: str
    camera: str
    stages: np.ndarray  # float64[K] nominal completion
    frames: np.ndarray  # uint8[K, H, W, 3]
    progress: np.ndarray  # float32[K] task progress of each keyframe
    steps: np.ndarray  # float32[K] control step of each keyframe (fraction = physics substep)
    reached: np.ndarray  # bool[K]
    trace: np.ndarray  # float32[T+1] progress at every step
    success: bool
    success_step: int
    # Per field of episode_store.STATE_FIELDS + POSE_FIELDS, [K, ...]; None from the frame cache.
    states: Mapping[str, np.ndarray] | None = None

    @property
    def valid(self) -> bool:
        """Successful with every intermediate stage reached (usable as a benchmark episode).

        The 100 % frame may be the fallback (best successful frame); its progress is kept in
        ``progress`` and reported, so a shortfall is visible rather than hidden.
        """
        return bool(self.success and np.all(self.reached[:-1]))

    def stage_indices(self, stages: Sequence[float]) -> np.ndarray:
        """Index of each of ``stages`` among this episode's stages (each must be one of them)."""
        idx = []
        for s in stages:
            hit = np.flatnonzero(np.isclose(self.stages, s, atol=1e-6))
            if hit.size != 1:
                raise ValueError(f"stage {s} not among the rollout's stages {self.stages.tolist()}")
            idx.append(int(hit[0]))
        return np.asarray(idx)

    def at_stages(self, stages: Sequence[float]) -> Episode:
        """The sub-episode at ``stages`` (each must be one of ``self.stages``)."""
        ix = self.stage_indices(stages)
        states = None if self.states is None else {k: v[ix] for k, v in self.states.items()}
        return dataclasses.replace(
            self,
            stages=self.stages[ix],
            frames=self.frames[ix],
            progress=self.progress[ix],
            steps=self.steps[ix],
            reached=self.reached[ix],
            states=states,
        )


_SCALARS = ("task", "seed", "goal", "camera", "success", "success_step")
_ARRAYS = ("stages", "frames", "progress", "steps", "reached", "trace")
# What the stored file keeps of an episode besides its states (the task gives goal and camera).
_STORED = ("seed", "success", "success_step", "stages", "progress", "steps", "reached", "trace")


def _cache_path(cache_dir: Path, handle: TaskHandle, seed: int, stages: np.ndarray, hw) -> Path:
    key = (CACHE_VERSION, handle.config_repr, handle.n_steps, stages.round(6).tolist(), hw)
    return store.frame_cache_path(cache_dir, handle.name, seed, key)


def _from_arrays(z: Mapping[str, np.ndarray], **extra: Any) -> Episode:
    """An ``Episode`` from the arrays of a cache file or a stored entry (+ ``extra`` fields)."""
    scalars = dict(
        seed=int(z["seed"]), success=bool(z["success"]), success_step=int(z["success_step"])
    )
    scalars.update({k: str(z[k]) for k in ("task", "goal", "camera") if k in z})
    arrays = {k: z[k] for k in _ARRAYS if k in z}
    arrays["stages"] = arrays["stages"].astype(np.float64)
    return Episode(**{**scalars, **arrays, **extra})


class _Compiled:
    """One task's jitted rollout and renderer, built once per ``collect_episodes`` call.

    ``jax.jit`` caches on function identity, so rebuilding the closures every round would
    recompile the whole MJX rollout (minutes on CPU) for each batch of retried seeds.
    """

    def __init__(self, handle: TaskHandle, stages: np.ndarray):
        run = make_rollout(handle.env, handle.oracle, stages, handle.n_steps)
        self.rollout = jax.jit(jax.vmap(run))
        self.render = _renderer(handle)


def _renderer(handle: TaskHandle) -> Callable[[Any], jax.Array]:
    return jax.jit(lambda d: render_keyframes(handle.render_fn, d))


def _frames(handle: TaskHandle, render: Callable, data: Any) -> np.ndarray:
    frames = np.asarray(render(data))
    if frames.dtype != np.uint8 or frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(
            f"{handle.name}: render_fn must return uint8[H, W, 3], got {frames.dtype} "
            f"{frames.shape[1:]}"
        )
    return frames


def _states(data: Any) -> dict[str, np.ndarray] | None:
    """The stored-state fields of a [K, ...] ``mjx.Data`` (None for a non-MJX env's data)."""
    fields = store.STATE_FIELDS + store.POSE_FIELDS
    if not all(hasattr(data, f) for f in fields):
        return None
    return {f: np.asarray(getattr(data, f)) for f in fields}


def _roll(handle, compiled: _Compiled, seeds: Sequence[int], stages, pad_to: int) -> list[Episode]:
    """Roll out ``seeds`` in one vmapped jit (padded to ``pad_to``: one compiled shape)."""
    padded = list(seeds) + [seeds[-1]] * max(0, pad_to - len(seeds))
    rngs = jax.vmap(jax.random.PRNGKey)(np.asarray(padded, dtype=np.uint32))
    res = compiled.rollout(rngs)
    out = []
    for i, seed in enumerate(seeds):
        data_i = jax.tree_util.tree_map(lambda x, i=i: x[i], res.keyframe_data)
        out.append(
            Episode(
                task=handle.name,
                seed=int(seed),
                goal=handle.goal,
                camera=handle.camera,
                stages=stages.astype(np.float64),
                frames=_frames(handle, compiled.render, data_i),
                progress=np.asarray(res.keyframe_progress[i]),
                steps=np.asarray(res.keyframe_step[i]),
                reached=np.asarray(res.reached[i]),
                trace=np.asarray(res.progress[i]),
                success=bool(res.success[i]),
                success_step=int(res.success_step[i]),
                states=_states(data_i),
            )
        )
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
                cached[s] = _from_arrays(store.read_npz(path))
            else:
                missing.append(s)
        if missing:
            t0 = time.perf_counter()
            compiled = compiled or _Compiled(handle, st)
            for ep in _roll(handle, compiled, missing, st, pad_to=batch):
                cached[ep.seed] = ep
                if cache_dir is not None:
                    path = _cache_path(cache_dir, handle, ep.seed, st, hw)
                    store.write_npz(path, {k: getattr(ep, k) for k in _SCALARS + _ARRAYS})
            log(f"  {handle.name}: rolled out seeds {missing} in {time.perf_counter() - t0:.1f}s")
        for s in seeds:
            (valid if cached[s].valid else rejected).append(cached[s])
    return valid[:n_valid], rejected


def keyframe_data(env: Any, states: Mapping[str, np.ndarray]) -> Any:
    """A [K, ...] ``mjx.Data`` of ``env`` with the stored ``states`` (model defaults elsewhere)."""
    import mujoco  # local: only MJX tasks have stored states
    from mujoco import mjx

    k = int(next(iter(states.values())).shape[0])
    # put_data converts on the host (milliseconds); mjx.make_data runs op by op (seconds).
    # The frames are rendered from public fields only, so JAX-layout data serves any backend.
    base = mjx.put_data(env.mj_model, mujoco.MjData(env.mj_model), impl="jax")
    data = jax.tree_util.tree_map(lambda x: np.broadcast_to(np.asarray(x), (k, *np.shape(x))), base)
    return data.replace(**{f: np.asarray(v) for f, v in states.items()})


def stored_episodes(
    handle: TaskHandle, path: Path | None = None
) -> tuple[list[Episode], list[int]]:
    """The stored paper episodes of ``handle``'s task rendered by its ``render_fn``, and the
    seeds rejected before them; raises if they are missing or stale (see ``episode_store``)."""
    path = path or store.default_store_path()
    entry = store.read_store(path, handle.name, paper_fingerprint(handle))
    render = _renderer(handle)
    out = []
    for z in entry["episodes"]:
        frames = _frames(handle, render, keyframe_data(handle.env, z["states"]))
        extra = dict(task=handle.name, goal=handle.goal, camera=handle.camera)
        out.append(_from_arrays(z, frames=frames, states=dict(z["states"]), **extra))
    return out, entry["rejected"]


def regenerate(
    path: Path | None = None,
    tasks: Sequence[str] = paper.TASK_ORDER,
    *,
    write: bool = True,
    log: Callable[[str], None] = print,
) -> dict[str, dict]:
    """Roll the paper episodes out live and (``write``) store their keyframe states.

    Checks that rendering the stored states reproduces the rollout's frames exactly, and logs
    per task whether the new states differ from those already stored.
    """
    path = Path(path or store.default_store_path())
    entries = {}
    for name in tasks:
        handle = default_task_loader(name)
        n = paper.episodes_per_task([name])[name]
        valid, rejected = collect_episodes(handle, n, paper.PAPER_STAGES, cache_dir=None, log=log)
        render = _renderer(handle)
        for ep in valid:
            again = _frames(handle, render, keyframe_data(handle.env, ep.states))
            if not np.array_equal(again, ep.frames):
                raise RuntimeError(
                    f"{name} seed {ep.seed}: frames rendered from the stored fields differ from "
                    f"the rollout's; episode_store.POSE_FIELDS misses a field render_fn reads"
                )
        entries[name] = dict(
            fingerprint=paper_fingerprint(handle),
            rejected=[e.seed for e in rejected],
            episodes=[{**{k: getattr(e, k) for k in _STORED}, "states": e.states} for e in valid],
        )
        log(f"{name}: seeds {[e.seed for e in valid]}, {store.compare(path, name, entries[name])}")
    if write:
        store.write_store(path, entries)
        log(f"wrote {path}")
    return entries
