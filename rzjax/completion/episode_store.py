"""Files of benchmark episodes: the shipped paper-episode states and the per-run frame cache.

Two formats, both ``.npz`` of plain arrays (no pickles):

* The **paper episodes** (``rzjax/assets/completion/paper_episodes.npz``, package data): the
  keyframe *states* of the six oracle episodes, not frames. Per keyframe it keeps the physical
  state (``STATE_FIELDS``) and the kinematics the rollout recorded (``POSE_FIELDS``, what the
  renderer reads), so rendering them reproduces the rollout's frames exactly at any resolution
  without running physics. Each task's entry carries a fingerprint of the task's MuJoCo model,
  config, goal and the keyframe rules; a task that no longer matches is refused as stale.
* The **frame cache** (``<out>/cache/<task>_seed<k>_<hash>.npz``): rendered keyframes of live
  rollouts, so a rerun with another model skips physics and rendering.
"""

from __future__ import annotations

import hashlib
import inspect
import sys
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from rzjax.atomic import atomic_path

__all__ = [
    "FORMAT",
    "POSE_FIELDS",
    "REGENERATE_COMMAND",
    "STATE_FIELDS",
    "MissingEpisodesError",
    "StaleEpisodesError",
    "code_digest",
    "compare",
    "default_store_path",
    "frame_cache_path",
    "model_digest",
    "read_npz",
    "read_store",
    "write_npz",
    "write_store",
]

FORMAT = "rzjax-completion-paper-episodes/1"  # bump when the file layout changes
REGENERATE_COMMAND = "python -m rzjax.completion.episodes_cli --regenerate"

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


def default_store_path() -> Path:
    """The shipped paper-episode file inside the installed ``rzjax.assets`` package."""
    return Path(str(resources.files("rzjax.assets"))) / "completion" / "paper_episodes.npz"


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


def frame_cache_path(cache_dir: Path, name: str, seed: int, key: Any) -> Path:
    """``<cache_dir>/<name>_seed<seed>_<digest of key>.npz``: one live episode's frames."""
    digest = hashlib.sha1(repr(key).encode()).hexdigest()[:10]
    return Path(cache_dir) / f"{name}_seed{seed}_{digest}.npz"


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
        pre = f"{name}/{i}/"
        ep = {
            k[len(pre) :]: v for k, v in flat.items() if k.startswith(pre) and "/states/" not in k
        }
        ep["states"] = {
            k[len(pre + "states/") :]: v for k, v in flat.items() if k.startswith(pre + "states/")
        }
        episodes.append(ep)
    return {
        "fingerprint": fingerprint,
        "rejected": flat[f"{name}/rejected"].tolist(),
        "episodes": episodes,
    }


UNCHANGED = "unchanged"  # what ``compare`` says of an entry equal to the stored one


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
