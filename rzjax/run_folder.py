"""A run folder belongs to one run: refuse to mix runs, resume from the newest good checkpoint.

Layout: ``metadata.json`` (config, goal sentences, code version, resume history),
``metrics.csv`` (one row per evaluation), ``tb/`` (TensorBoard), ``checkpoints/<step:012d>/``
(Brax checkpoints), ``final.json`` and plots. Every file is written atomically (temp file +
rename), so a cut mid-write leaves the previous version, never half a file.

``prepare`` decides how a run starts: a fresh folder; an existing run only with ``resume``
(same config, from its newest *complete and loadable* checkpoint, metrics cut back to that
step) or ``overwrite`` (the folder is cleared first). Checkpoint completeness uses orbax's own
commit marker (``commit_success.txt``) plus Brax's ``config.json``, which it writes last.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
from typing import Any, NamedTuple

from rzjax import atomic
from rzjax.errors import UserError

RUN_FILES = ("metadata.json", "metrics.csv", "checkpoints", "final.json")
CHECKPOINT_MARKERS = ("commit_success.txt", "_METADATA", "config.json")
# Config fields that may change on resume (the budget and the evaluation schedule).
RESUMABLE_CHANGES = {"num_timesteps", "num_evals"}

__all__ = ["PYTHON_NAMES", "OptionNames", "RunExistsError", "ResumePoint", "atomic_write",
           "checkpoint_complete", "code_version", "newest_good_checkpoint", "prepare"]


class RunExistsError(UserError):
    """The output folder already holds another run."""


class OptionNames(NamedTuple):
    """How ``prepare``'s messages name the options that fix a problem (a CLI passes its flags)."""

    out: str
    resume: str
    overwrite: str


PYTHON_NAMES = OptionNames(out="out_dir", resume="resume=True", overwrite="overwrite=True")


class ResumePoint(NamedTuple):
    """Where a run starts: checkpoint path (None = from scratch), its step, rows kept."""

    checkpoint: str | None
    step: int
    rows: list[dict[str, float]]
    metadata: dict[str, Any] | None  # the recorded metadata of the resumed run


def atomic_write(path: str, text: str) -> None:
    """Write ``text`` to ``path`` atomically (``rzjax.atomic.write_text``)."""
    atomic.write_text(path, text)


def atomic_write_json(path: str, obj: Any) -> None:
    """``atomic_write`` of ``obj`` as indented JSON."""
    atomic.write_json(path, obj)


def code_version() -> str:
    """rzjax's version, plus the git commit (and '-dirty') when run from a checkout."""
    from importlib import metadata

    try:
        version = metadata.version("rzjax")
    except metadata.PackageNotFoundError:
        version = "unknown"
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        rev = subprocess.run(["git", "-C", here, "describe", "--always", "--dirty"],
                             capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return version
    return f"{version}+{rev.stdout.strip()}" if rev.returncode == 0 and rev.stdout else version


def checkpoint_complete(path: str) -> bool:
    """Whether a checkpoint folder carries orbax's commit marker and Brax's config.json."""
    return all(os.path.isfile(os.path.join(path, m)) for m in CHECKPOINT_MARKERS) and \
        os.path.getsize(os.path.join(path, "config.json")) > 0


def newest_good_checkpoint(ckpt_dir: str, log=print) -> tuple[str | None, int]:
    """(path, step) of the newest complete checkpoint that loads; older ones are tried in turn
    and every skipped one is reported through ``log``. (None, 0) if there is none."""
    from rzjax import quiet_imports

    with quiet_imports.quiet():  # mujoco.mjx's import notices (via brax)
        from brax.training import checkpoint as brax_ckpt

    if not os.path.isdir(ckpt_dir):
        return None, 0
    for step in sorted((int(d) for d in os.listdir(ckpt_dir) if d.isdigit()), reverse=True):
        path = os.path.join(ckpt_dir, f"{step:012d}")
        if not checkpoint_complete(path):
            log(f"skipping checkpoint {path}: incomplete (no commit marker or config.json)")
            continue
        try:
            brax_ckpt.load(path)
        except Exception as e:  # orbax raises many types for damaged files
            log(f"skipping checkpoint {path}: it does not load ({type(e).__name__})")
            continue
        return path, step
    return None, 0


def _comparable(meta: dict[str, Any]) -> dict[str, Any]:
    ppo = {k: v for k, v in (meta.get("ppo") or {}).items() if k not in RESUMABLE_CHANGES}
    keys = ("task", "reward", "seed", "reward_zero", "task_overrides", "clip", "goal")
    return {**{k: meta.get(k) for k in keys}, **{f"ppo.{k}": v for k, v in ppo.items()}}


def config_differences(recorded: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """Names of the fields that differ between a recorded run and a new one (JSON-normalised)."""
    a = json.loads(json.dumps(_comparable(recorded), default=str))
    b = json.loads(json.dumps(_comparable(new), default=str))
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def _holds_run(out_dir: str) -> bool:
    return os.path.isdir(out_dir) and any(os.path.exists(os.path.join(out_dir, f))
                                          for f in RUN_FILES)


def _check_writable(out_dir: str, names: OptionNames) -> None:
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise UserError(f"{names.out} {out_dir} is a file, not a folder; pick a folder path")
    try:
        os.makedirs(out_dir, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out_dir, prefix=".write-test-"):
            pass
    except OSError as e:
        raise UserError(f"cannot write the run folder {out_dir} ({e.strerror or e}); "
                        f"pick a writable {names.out}") from e


def prepare(out_dir: str, metadata: dict[str, Any], *, resume: bool, overwrite: bool,
            log=print, names: OptionNames = PYTHON_NAMES) -> ResumePoint:
    """Validate ``out_dir`` for a run described by ``metadata``; the ``ResumePoint`` to use.

    Messages name the fixes as ``names`` spells them (Python's keywords by default).
    """
    from rzjax.logging_utils import read_csv

    out_dir = os.path.abspath(out_dir)
    if resume and overwrite:
        raise UserError(f"{names.resume} and {names.overwrite} contradict each other; pass one "
                        "of them")
    if _holds_run(out_dir):
        if overwrite:
            log(f"{names.overwrite}: clearing the earlier run in {out_dir}")
            shutil.rmtree(out_dir)
        elif not resume:
            raise RunExistsError(
                f"{out_dir} already holds a run; pass {names.resume} to continue it or "
                f"{names.overwrite} to replace it (or choose another {names.out})")
    _check_writable(out_dir, names)
    if not resume:
        return ResumePoint(None, 0, [], None)
    meta_path = os.path.join(out_dir, "metadata.json")
    if not os.path.isfile(meta_path):
        log(f"{names.resume}: no earlier run in {out_dir}; starting a new run")
        return ResumePoint(None, 0, [], None)
    try:
        with open(meta_path) as f:
            recorded = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        raise UserError(f"cannot resume: {meta_path} is unreadable ({e}); pass "
                        f"{names.overwrite} to start this run folder afresh") from e
    diff = config_differences(recorded, metadata)
    if diff:
        raise UserError(f"cannot resume {out_dir}: the run was recorded with other settings "
                        f"({', '.join(diff)}); use the same settings, or {names.overwrite} / "
                        f"another {names.out}")
    path, step = newest_good_checkpoint(os.path.join(out_dir, "checkpoints"), log=log)
    if path is None:
        log(f"{names.resume}: {out_dir} has no usable checkpoint yet; starting over from step 0")
        return ResumePoint(None, 0, [], recorded)
    csv_path = os.path.join(out_dir, "metrics.csv")
    rows = read_csv(csv_path) if os.path.isfile(csv_path) else []
    kept = [r for r in rows if r["step"] <= step]
    log(f"{names.resume}: continuing {out_dir} from step {step} ({path})")
    return ResumePoint(path, step, kept, recorded)
