"""Benchmark episodes: cached keyframes of successful oracle rollouts (host orchestration)."""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import numpy as np

from rzjax.completion.rollout import make_rollout, render_keyframes

__all__ = [
    "CACHE_VERSION",
    "NoSuccessError",
    "Episode",
    "TaskHandle",
    "collect_episodes",
    "default_task_loader",
    "select_stages",
]

CACHE_VERSION = "v1"  # bump when rollout/keyframe semantics change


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
    config_repr: str  # part of the cache key, so a changed task config or code re-rolls


def default_task_loader(name: str, height: int = 224, width: int = 224) -> TaskHandle:
    """Build ``rzjax.tasks.make(name)``, its oracle and its camera renderer."""
    import rzjax.tasks as tasks
    from rzjax.tasks.base import oracle

    env = tasks.make(name)
    orc = oracle(env)
    return TaskHandle(
        name=name,
        env=env,
        oracle=orc,
        render_fn=env.render_fn(height, width),
        goal=env.goal,
        camera=env.camera,
        n_steps=int(env.episode_length),
        config_repr=f"{env.config!r} code {code_digest(*type(env).__mro__, orc.act)}",
    )


def code_digest(*objects: Any) -> str:
    """Digest of the source modules of ``objects`` (a task class, its oracle), so cached
    episodes are re-rolled when the task or oracle code changes, not only its config."""
    h = hashlib.sha1()
    modules = {getattr(inspect.getmodule(o), "__name__", "") for o in objects}
    for name in sorted(m for m in modules if m.startswith("rzjax")):  # not builtins / brax
        h.update(inspect.getsource(sys.modules[name]).encode())
    return h.hexdigest()[:12]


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
    steps: np.ndarray  # int32[K] control step of each keyframe
    reached: np.ndarray  # bool[K]
    trace: np.ndarray  # float32[T+1] progress at every step
    success: bool
    success_step: int

    @property
    def valid(self) -> bool:
        """Successful with every intermediate stage reached (usable as a benchmark episode).

        The 100 % frame may be the fallback (best successful frame); its progress is kept in
        ``progress`` and reported, so a shortfall is visible rather than hidden.
        """
        return bool(self.success and np.all(self.reached[:-1]))


def select_stages(ep: Episode, stages: Sequence[float]) -> Episode:
    """The sub-episode at ``stages`` (each must be one of ``ep.stages``)."""
    idx = []
    for s in stages:
        hit = np.flatnonzero(np.isclose(ep.stages, s, atol=1e-6))
        if hit.size != 1:
            raise ValueError(f"stage {s} not among the rollout's stages {ep.stages.tolist()}")
        idx.append(int(hit[0]))
    ix = np.asarray(idx)
    return dataclasses.replace(
        ep,
        stages=ep.stages[ix],
        frames=ep.frames[ix],
        progress=ep.progress[ix],
        steps=ep.steps[ix],
        reached=ep.reached[ix],
    )


def _cache_path(cache_dir: Path, handle: TaskHandle, seed: int, stages: np.ndarray, hw) -> Path:
    key = repr((CACHE_VERSION, handle.config_repr, handle.n_steps, stages.round(6).tolist(), hw))
    digest = hashlib.sha1(key.encode()).hexdigest()[:10]
    return cache_dir / f"{handle.name}_seed{seed}_{digest}.npz"


def _save(path: Path, ep: Episode) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez_compressed(
        tmp,
        task=ep.task,
        seed=ep.seed,
        goal=ep.goal,
        camera=ep.camera,
        stages=ep.stages,
        frames=ep.frames,
        progress=ep.progress,
        steps=ep.steps,
        reached=ep.reached,
        trace=ep.trace,
        success=ep.success,
        success_step=ep.success_step,
    )
    tmp.replace(path)


def _load(path: Path) -> Episode:
    with np.load(path, allow_pickle=False) as z:
        return Episode(
            task=str(z["task"]),
            seed=int(z["seed"]),
            goal=str(z["goal"]),
            camera=str(z["camera"]),
            stages=z["stages"].astype(np.float64),
            frames=z["frames"],
            progress=z["progress"],
            steps=z["steps"],
            reached=z["reached"],
            trace=z["trace"],
            success=bool(z["success"]),
            success_step=int(z["success_step"]),
        )


class _Compiled:
    """One task's jitted rollout and renderer, built once per ``collect_episodes`` call.

    ``jax.jit`` caches on function identity, so rebuilding the closures every round would
    recompile the whole MJX rollout (minutes on CPU) for each batch of retried seeds.
    """

    def __init__(self, handle: TaskHandle, stages: np.ndarray):
        run = make_rollout(handle.env, handle.oracle, stages, handle.n_steps)
        self.rollout = jax.jit(jax.vmap(run))
        self.render = jax.jit(lambda d: render_keyframes(handle.render_fn, d))


def _roll(
    handle: TaskHandle,
    compiled: _Compiled,
    seeds: Sequence[int],
    stages: np.ndarray,
    pad_to: int,
) -> list[Episode]:
    """Roll out ``seeds`` in one vmapped jit (padded to ``pad_to``: one compiled shape)."""
    padded = list(seeds) + [seeds[-1]] * max(0, pad_to - len(seeds))
    rngs = jax.vmap(jax.random.PRNGKey)(np.asarray(padded, dtype=np.uint32))
    res = compiled.rollout(rngs)
    render = compiled.render
    out = []
    for i, seed in enumerate(seeds):
        data_i = jax.tree_util.tree_map(lambda x, i=i: x[i], res.keyframe_data)
        frames = np.asarray(render(data_i))
        if frames.dtype != np.uint8 or frames.ndim != 4 or frames.shape[-1] != 3:
            raise ValueError(
                f"{handle.name}: render_fn must return uint8[H, W, 3], got {frames.dtype} "
                f"{frames.shape[1:]}"
            )
        out.append(
            Episode(
                task=handle.name,
                seed=int(seed),
                goal=handle.goal,
                camera=handle.camera,
                stages=stages.astype(np.float64),
                frames=frames,
                progress=np.asarray(res.keyframe_progress[i]),
                steps=np.asarray(res.keyframe_step[i]),
                reached=np.asarray(res.reached[i]),
                trace=np.asarray(res.progress[i]),
                success=bool(res.success[i]),
                success_step=int(res.success_step[i]),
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
                cached[s] = _load(path)
            else:
                missing.append(s)
        if missing:
            t0 = time.perf_counter()
            compiled = compiled or _Compiled(handle, st)
            for ep in _roll(handle, compiled, missing, st, pad_to=batch):
                cached[ep.seed] = ep
                if cache_dir is not None:
                    _save(_cache_path(cache_dir, handle, ep.seed, st, hw), ep)
            log(f"  {handle.name}: rolled out seeds {missing} in {time.perf_counter() - t0:.1f}s")
        for s in seeds:
            (valid if cached[s].valid else rejected).append(cached[s])
    return valid[:n_valid], rejected
