"""Benchmark episodes: what one is, the tasks they come from, and the stored paper episodes.

An ``Episode`` holds the keyframes of one successful oracle rollout at nominal completion
stages. Live episodes are rolled out in MJX by ``rollout.collect_episodes`` (minutes of XLA
compile on a CPU); the paper's six come from keyframe *states* shipped with rzjax
(``stored_episodes``, seconds on a CPU), which ``rollout.regenerate`` writes.

The shipped file (``rzjax/assets/completion/paper_episodes.npz``, package data, ``.npz`` of plain
arrays, no pickles) keeps per keyframe the physical state (``STATE_FIELDS``) and the kinematics
the rollout recorded (``POSE_FIELDS``, what the renderer reads), so rendering them reproduces the
rollout's frames exactly at any resolution without running physics. Each task's entry carries a
fingerprint of the task's MuJoCo model, config, goal and the keyframe rules; a task that no
longer matches is refused as stale. ``reference_states`` gives training the same states.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import sys
from collections.abc import Callable, Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import jax
import numpy as np

from rzjax.atomic import atomic_path
from rzjax.completion import paper

__all__ = ["CACHE_VERSION", "END_TOL", "FORMAT", "POSE_FIELDS", "STATE_FIELDS", "Episode",
           "MissingEpisodesError", "StaleEpisodesError", "TaskHandle", "compare",
           "default_store_path", "default_task_loader", "paper_fingerprint", "read_npz",
           "read_store", "reference_states", "stored_episodes", "task_fingerprint", "write_npz",
           "write_store"]

CACHE_VERSION = "v1"  # bump when rollout/keyframe semantics change (invalidates both caches)
END_TOL = 0.03  # the 100 % keyframe needs progress >= 1 - END_TOL (and success)
FORMAT = "rzjax-completion-paper-episodes/1"  # bump when the file layout changes
REGENERATE_COMMAND = "python bench/completion_sense.py --regenerate-episodes"
UNCHANGED = "unchanged"  # what ``compare`` says of an entry equal to the stored one

# The physical state of a keyframe: enough for mujoco.mj_forward to rebuild everything else.
STATE_FIELDS = ("qpos", "qvel", "act", "ctrl", "mocap_pos", "mocap_quat", "time")
# Kinematics as the rollout recorded them. After mjx.step these come from the last substep's
# *start* (MuJoCo integrates after computing them), so a fresh forward of ``qpos`` would move
# every frame by one substep; the stored poses keep the frames identical to the rollout's.
POSE_FIELDS = ("xpos", "xmat", "geom_xpos", "geom_xmat", "cam_xpos", "cam_xmat")


class MissingEpisodesError(FileNotFoundError):
    """The paper-episode file, or a task's entry in it, does not exist."""


class StaleEpisodesError(RuntimeError):
    """The stored episodes were generated for another task model, config or keyframe rule."""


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
    return TaskHandle(
        name, env, orc, env.render_fn(height, width), env.goal, env.camera,
        n_steps=int(env.episode_length),
        config_repr=f"{env.config!r} code {code_digest(*type(env).__mro__, orc.act)}",
        fingerprint=task_fingerprint(name, env),
    )


def task_fingerprint(name: str, env: Any) -> str:
    """Digest of what a task's stored episodes depend on that can be read without running it:
    the compiled MuJoCo model, the config, the goal, the camera and the episode length.

    Source code is left out on purpose: a refactor that keeps the model and config keeps the
    stored states (the tests check them against the task's progress and a fresh rollout).
    """
    parts = (name, env.goal, env.camera, _model_config_repr(env.config), int(env.episode_length))
    key = repr((*parts, model_digest(env.mj_model)))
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
        raise MissingEpisodesError(
            f"task {handle.name!r} has no fingerprint (a custom TaskHandle), so no stored "
            "episodes apply; roll its episodes out live (BenchConfig(paper_episodes='rollout'))"
        )
    return _stored_fingerprint(handle.fingerprint)


def _stored_fingerprint(task_fp: str) -> str:
    key = repr((CACHE_VERSION, task_fp, paper.PAPER_STAGES, END_TOL))
    return hashlib.sha1(key.encode()).hexdigest()[:16]


def model_digest(mj_model: Any) -> str:
    """Digest of every number and name a compiled ``mujoco.MjModel`` holds.

    Floats are rounded to 1e-6 first, so the last-bit noise a different CPU may leave in
    compiled quantities (mesh inertias) does not read as a changed model.
    """
    h = hashlib.sha1()
    for key, value in _model_items(mj_model, ""):
        arr = np.asarray(value)
        if arr.dtype.kind in "fc":
            arr = np.round(arr.astype(np.float64), 6) + 0.0  # + 0.0: -0.0 and 0.0 hash alike
        h.update(key.encode())
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()[:16]


# MjModel.opt (physics), .vis (scene), .stat and the structs nested in .vis.
_STRUCTS = ("opt", "vis", "stat", "global_", "headlight", "map", "quality", "scale")


def _model_items(obj: Any, prefix: str, depth: int = 0):
    """(dotted name, value) of the arrays and numbers of ``obj`` and its option structs."""
    for name in sorted(n for n in dir(obj) if not n.startswith("_")):
        value = getattr(obj, name)
        if isinstance(value, np.ndarray | int | float | bytes) and not isinstance(value, bool):
            yield prefix + name, value
        elif depth < 2 and name in _STRUCTS:
            yield from _model_items(value, f"{prefix}{name}.", depth + 1)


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
    steps: np.ndarray  # float32[K] control step of each keyframe (fraction = physics substep)
    reached: np.ndarray  # bool[K]
    trace: np.ndarray  # float32[T+1] progress at every step
    success: bool
    success_step: int
    # Per field of STATE_FIELDS + POSE_FIELDS, [K, ...]; None from the frame cache.
    states: Mapping[str, np.ndarray] | None = None
    # float32[K, D] embeddings of the keyframes and their captions (evaluator.embed_episodes).
    image_emb: np.ndarray | None = None
    caption_emb: np.ndarray | None = None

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
        keyed = ("stages", "frames", "progress", "steps", "reached", "image_emb", "caption_emb")
        sliced = {k: None if getattr(self, k) is None else getattr(self, k)[ix] for k in keyed}
        states = None if self.states is None else {k: v[ix] for k, v in self.states.items()}
        return dataclasses.replace(self, states=states, **sliced)

    @classmethod
    def from_arrays(cls, z: Mapping[str, np.ndarray], **extra: Any) -> Episode:
        """An episode from the arrays of a frame-cache file or a stored entry (+ ``extra``)."""
        scalars = dict(
            seed=int(z["seed"]), success=bool(z["success"]), success_step=int(z["success_step"])
        )
        scalars.update({k: str(z[k]) for k in ("task", "goal", "camera") if k in z})
        arrays = {k: z[k] for k in EPISODE_ARRAYS if k in z}
        arrays["stages"] = arrays["stages"].astype(np.float64)
        return cls(**{**scalars, **arrays, **extra})


EPISODE_ARRAYS = ("stages", "frames", "progress", "steps", "reached", "trace")
# What the stored file keeps of an episode besides its states (the task gives goal and camera).
STORED_FIELDS = ("seed", "success", "success_step", "stages", "progress", "steps", "reached",
                 "trace")


def renderer(handle: TaskHandle) -> Callable[[Any], np.ndarray]:
    """``[K, ...] mjx.Data -> uint8[K, H, W, 3]`` frames by ``handle.render_fn``, checked."""
    # lax.map, not vmap: the same frames (bit for bit), and XLA compiles the renderer for one
    # frame, ~1.5x faster on a CPU (the renderer's compile dominates the stored-episode path).
    render = jax.jit(lambda d: jax.lax.map(handle.render_fn, d))

    def frames(data: Any) -> np.ndarray:
        out = np.asarray(render(data))
        if out.dtype != np.uint8 or out.ndim != 4 or out.shape[-1] != 3:
            raise ValueError(f"{handle.name}: render_fn must return uint8[H, W, 3], got "
                             f"{out.dtype} {out.shape[1:]}")
        return out

    return frames


def default_store_path() -> Path:
    """The shipped paper-episode file inside the installed ``rzjax.assets`` package."""
    return Path(str(resources.files("rzjax.assets"))) / "completion" / "paper_episodes.npz"


def write_npz(path: Path, arrays: Mapping[str, Any]) -> Path:
    """Write ``arrays`` to ``path`` atomically (temporary file + rename), compressed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:  # unique per writer: parallel processes never mix files
        np.savez_compressed(tmp, **dict(arrays))
    return path


def read_npz(path: Path) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` file (no pickles)."""
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def write_store(path: Path, tasks: Mapping[str, Mapping[str, Any]]) -> Path:
    """Write the paper-episode file: ``tasks[name]`` holds ``fingerprint``, ``rejected`` and
    ``episodes`` (a list of dicts of arrays, ``states`` a dict of per-field [K, ...] arrays).

    Entries of other tasks already in the file are kept, so one task can be regenerated alone.
    """
    flat: dict[str, Any] = {}
    if Path(path).is_file():
        old = read_npz(path)
        if str(old.get("format", "")) == FORMAT:
            flat = {k: v for k, v in old.items() if "/" in k and k.split("/")[0] not in tasks}
    flat["format"] = np.asarray(FORMAT)
    for name, entry in tasks.items():
        flat[f"{name}/fingerprint"] = np.asarray(entry["fingerprint"])
        flat[f"{name}/rejected"] = np.asarray(entry["rejected"], np.int64)
        flat[f"{name}/n_episodes"] = np.asarray(len(entry["episodes"]))
        for i, ep in enumerate(entry["episodes"]):
            for key, value in ep.items():
                if key == "states":
                    for field, arr in value.items():
                        flat[f"{name}/{i}/states/{field}"] = np.asarray(arr)
                else:
                    flat[f"{name}/{i}/{key}"] = np.asarray(value)
    return write_npz(path, flat)


def read_store(path: Path, name: str, fingerprint: str) -> dict[str, Any]:
    """Task ``name``'s entry of the paper-episode file, checked against ``fingerprint``.

    Raises ``MissingEpisodesError`` (no file, or no entry for the task) or
    ``StaleEpisodesError`` (the entry was made for another model/config), each naming the fix.
    """
    path = Path(path)
    fix = f"regenerate it with `{REGENERATE_COMMAND}` (minutes on a CPU)"
    if not path.is_file():
        raise MissingEpisodesError(f"no stored paper episodes at {path}; {fix}")
    flat = read_npz(path)
    if str(flat.get("format", "")) != FORMAT:
        raise StaleEpisodesError(
            f"{path} has format {str(flat.get('format', '?'))!r}, this rzjax reads {FORMAT!r}; "
            f"{fix}"
        )
    if f"{name}/fingerprint" not in flat:
        stored = sorted({k.split("/")[0] for k in flat if "/" in k})
        raise MissingEpisodesError(
            f"{path} has no paper episodes of task {name!r} (it has {stored}); {fix}"
        )
    if str(flat[f"{name}/fingerprint"]) != fingerprint:
        raise StaleEpisodesError(
            f"the stored paper episodes of {name!r} in {path} were generated for another task "
            f"model, config or keyframe rule (fingerprint {str(flat[f'{name}/fingerprint'])}, "
            f"the task now gives {fingerprint}); {fix}"
        )
    episodes = []
    for i in range(int(flat[f"{name}/n_episodes"])):
        pre, states = f"{name}/{i}/", f"{name}/{i}/states/"
        ep = {k[len(pre) :]: v for k, v in flat.items()
              if k.startswith(pre) and not k.startswith(states)}
        ep["states"] = {k[len(states) :]: v for k, v in flat.items() if k.startswith(states)}
        episodes.append(ep)
    return {"fingerprint": fingerprint, "rejected": flat[f"{name}/rejected"].tolist(),
            "episodes": episodes}


def compare(path: Path, name: str, new: Mapping[str, Any]) -> str:
    """How a new entry of task ``name`` differs from the stored one (a phrase for the log;
    ``UNCHANGED`` when it does not)."""
    try:
        old = read_store(path, name, new["fingerprint"])
    except (MissingEpisodesError, StaleEpisodesError) as e:
        return f"no comparable stored entry ({type(e).__name__})"
    if [int(e["seed"]) for e in old["episodes"]] != [int(e["seed"]) for e in new["episodes"]]:
        return "CHANGED: other seeds"
    worst = max(
        float(np.max(np.abs(np.asarray(a["states"]["qpos"]) - b["states"]["qpos"])))
        for a, b in zip(old["episodes"], new["episodes"], strict=True)
    )
    return UNCHANGED if worst == 0.0 else f"CHANGED: max |delta qpos| {worst:.2e}"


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
    seeds rejected before them; raises if they are missing or stale (``read_store``)."""
    entry = read_store(path or default_store_path(), handle.name, paper_fingerprint(handle))
    frames = renderer(handle)
    out = []
    for z in entry["episodes"]:
        extra = dict(task=handle.name, goal=handle.goal, camera=handle.camera)
        out.append(Episode.from_arrays(z, frames=frames(keyframe_data(handle.env, z["states"])),
                                       states=dict(z["states"]), **extra))
    return out, entry["rejected"]


def reference_states(name: str, env: Any, path: Path | None = None) -> tuple[Any, Any]:
    """(start, goal) ``mjx.Data`` batches of task ``name``'s stored paper episodes.

    A relative completion threshold (``RewardZeroConfig(tau_mode="relative")``) needs the
    potential's rise from start to goal, measured on the episodes the benchmark scores: their
    0 % keyframe (the reset state) and 100 % keyframe (success, progress >= 0.97), rendered later
    by the reward's own render function (the training frames). ``env`` is the task as trained;
    episodes stored for another model or config are refused (``StaleEpisodesError``), as is a
    task without stored episodes (``MissingEpisodesError``).
    """
    if name not in paper.TASK_ORDER:
        raise MissingEpisodesError(
            f"only the completion-sense tasks ({', '.join(paper.TASK_ORDER)}) have stored "
            "episodes")
    entry = read_store(path or default_store_path(), name,
                       _stored_fingerprint(task_fingerprint(name, env)))
    states = [ep["states"] for ep in entry["episodes"]]
    fields = states[0].keys()

    def pick(index: int) -> Any:
        return keyframe_data(env, {f: np.stack([s[f][index] for s in states]) for f in fields})

    return pick(0), pick(-1)
