"""A run folder belongs to one run: refuse to mix runs, resume from the newest good checkpoint.

Layout: ``metadata.json`` (config, goal sentences, code version, resume history),
``metrics.csv`` (one row per evaluation), ``tb/`` (TensorBoard), ``checkpoints/<step:012d>/``
(Brax checkpoints), ``final.json`` and plots. Every file is written atomically (temp file +
rename), so a cut mid-write leaves the previous version, never half a file.

``prepare`` first claims the folder for this process (``rzjax.claim``: one run per folder,
even when two start at the same instant), then decides how the run starts: a fresh folder; an
existing run only with ``resume``
(same config, from its newest *complete and loadable* checkpoint, metrics cut back to that
step) or ``overwrite`` (the folder is cleared first). A checkpoint is written into a hidden
staging folder and renamed into place when whole (``save_checkpoint``); completeness is still
checked with orbax's commit marker (``commit_success.txt``) plus Brax's ``config.json``, for
folders written by other code.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from typing import Any, NamedTuple

from rzjax import atomic, noise
from rzjax import claim as claim_mod
from rzjax.claim import Claim
from rzjax.errors import UserError

RUN_FILES = ("metadata.json", "metrics.csv", "checkpoints", "final.json")
CHECKPOINT_MARKERS = ("commit_success.txt", "_METADATA", "config.json")
# Config fields that may change on resume (the budget and the evaluation schedule).
RESUMABLE_CHANGES = {"num_timesteps", "num_evals"}

__all__ = ["BRAX_PPO_CONFIG", "PYTHON_NAMES", "CheckpointWriteError", "OptionNames",
           "ResumePoint", "RunExistsError", "checkpoint_complete", "code_version",
           "newest_good_checkpoint", "prepare", "remove", "save_checkpoint",
           "write_ppo_network_config"]

BRAX_PPO_CONFIG = "ppo_network_config.json"  # brax.training.agents.ppo.checkpoint's file name
# brax.training.checkpoint._KERNEL_INIT_FN_KEYWORDS, plus the kwargs that go with them.
_INIT_KEYS = ("policy_network_kernel_init_fn", "value_network_kernel_init_fn",
              "q_network_kernel_init_fn", "mean_kernel_init_fn")


class RunExistsError(UserError):
    """The output folder already holds another run."""


class CheckpointWriteError(UserError):
    """A checkpoint could not be written (a full disk); the earlier ones are kept."""


class OptionNames(NamedTuple):
    """How ``prepare``'s messages name the options that fix a problem (a CLI passes its flags)."""

    out: str
    resume: str
    overwrite: str


PYTHON_NAMES = OptionNames(out="out_dir", resume="resume=True", overwrite="overwrite=True")


class ResumePoint(NamedTuple):
    """Where a run starts: checkpoint path (None = from scratch), its step, rows kept.

    ``prepare`` returns one for a run folder; ``rzjax.train.train(..., restore=...)`` resumes
    from ``checkpoint`` at ``step`` (``ResumePoint(path, step)`` for a checkpoint of your own).
    """

    checkpoint: str | None = None
    step: int = 0
    rows: Sequence[dict[str, float]] = ()  # the metrics rows up to the checkpoint
    metadata: dict[str, Any] | None = None  # the recorded metadata of the resumed run
    claim: Claim | None = None  # this process's claim on the folder (``rzjax.claim``)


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
            with noise.contained():  # orbax prints pages for a damaged file; one line here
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
    return os.path.isdir(out_dir) and any(os.path.lexists(os.path.join(out_dir, f))
                                          for f in RUN_FILES)


def _claim(out_dir: str, names: OptionNames) -> Claim:
    """The folder, made if missing and claimed: its claim file is the first thing written."""
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise UserError(f"{names.out} {out_dir} is a file, not a folder; pick a folder path")
    try:
        return claim_mod.claim(out_dir)
    except OSError as e:
        raise UserError(f"cannot write the run folder {out_dir} ({e.strerror or e}); "
                        f"pick a writable {names.out}") from e


def _clear(out_dir: str) -> None:
    """Remove everything in ``out_dir`` but the claim (which the caller holds)."""
    for name in os.listdir(out_dir):
        if name != claim_mod.CLAIM_FILE:
            remove(os.path.join(out_dir, name))


def remove(path: str) -> None:
    """Remove a file, a link (never what it points to) or a folder tree, if there."""
    if os.path.islink(path) or os.path.isfile(path):
        os.remove(path)
    elif os.path.isdir(path):
        shutil.rmtree(path)


def _read_record(meta_path: str, names: OptionNames) -> dict[str, Any]:
    """The recorded metadata of a run, checked for the shape ``prepare`` and resume read."""
    fix = f"pass {names.overwrite} to start this run folder afresh"
    try:
        with open(meta_path) as f:
            recorded = json.load(f)
    except (OSError, ValueError) as e:  # JSONDecodeError and bad UTF-8 are ValueErrors
        raise UserError(f"cannot resume: {meta_path} is unreadable ({e}); {fix}") from e
    shapes = {"ppo": dict, "reward_zero": (dict, type(None)), "task_overrides": dict,
              "goal": list, "resumes": list}
    if not isinstance(recorded, dict):
        problem = f"it holds a JSON {type(recorded).__name__}, not an object"
    else:
        wrong = [k for k, t in shapes.items() if k in recorded and not isinstance(recorded[k], t)]
        missing = [k for k in ("task", "ppo") if k not in recorded]
        problem = (f"fields {wrong} have the wrong type" if wrong else
                   f"it has no {missing}" if missing else "")
    if problem:
        raise UserError(f"cannot resume: {meta_path} is not an rzjax run record ({problem}); "
                        f"{fix}")
    return recorded


def prepare(out_dir: str, metadata: dict[str, Any], *, resume: bool, overwrite: bool,
            log=print, names: OptionNames = PYTHON_NAMES) -> ResumePoint:
    """Claim ``out_dir`` for a run described by ``metadata``; the ``ResumePoint`` to use.

    The folder is claimed (``rzjax.claim``) before anything is written there, so a second run
    into it is refused while this one lives; the claim rides on ``ResumePoint.claim`` and is
    released when the run ends (``RunFolder.on_end``) or the process exits. Messages name the
    fixes as ``names`` spells them (Python's keywords by default).
    """
    out_dir = os.path.abspath(out_dir)
    if resume and overwrite:
        raise UserError(f"{names.resume} and {names.overwrite} contradict each other; pass one "
                        "of them")
    held = _claim(out_dir, names)
    if held.stale:
        log(f"note: the last run in {out_dir} ({held.stale}) ended without releasing it")
    try:
        return _prepare_claimed(out_dir, metadata, resume, overwrite, log, names)._replace(
            claim=held)
    except BaseException:
        held.release()
        raise


def _prepare_claimed(out_dir: str, metadata: dict[str, Any], resume: bool, overwrite: bool,
                     log, names: OptionNames) -> ResumePoint:
    from rzjax.metrics_log import read_csv

    if _holds_run(out_dir):
        if overwrite:
            log(f"{names.overwrite}: clearing the earlier run in {out_dir}")
            _clear(out_dir)
        elif not resume:
            raise RunExistsError(
                f"{out_dir} already holds a run; pass {names.resume} to continue it or "
                f"{names.overwrite} to replace it (or choose another {names.out})")
    if not resume:
        return ResumePoint(None, 0, [], None)
    meta_path = os.path.join(out_dir, "metadata.json")
    if not os.path.isfile(meta_path):
        log(f"{names.resume}: no earlier run in {out_dir}; starting a new run")
        return ResumePoint(None, 0, [], None)
    recorded = _read_record(meta_path, names)
    diff = config_differences(recorded, metadata)
    if diff:
        raise UserError(f"cannot resume {out_dir}: the run was recorded with other settings "
                        f"({', '.join(diff)}); use the same settings, or {names.overwrite} / "
                        f"another {names.out}")
    path, step = newest_good_checkpoint(os.path.join(out_dir, "checkpoints"), log=log)
    if path is None:
        log(f"{names.resume}: {out_dir} has no usable checkpoint yet; starting over from step 0")
        return ResumePoint(None, 0, [], recorded)
    wanted = (metadata.get("ppo") or {}).get("num_timesteps")
    if isinstance(wanted, int) and step >= wanted:
        raise UserError(f"cannot resume {out_dir}: its newest checkpoint is at step {step}, "
                        f"already past the {wanted} steps asked for; ask for more steps")
    csv_path = os.path.join(out_dir, "metrics.csv")
    rows = read_csv(csv_path) if os.path.isfile(csv_path) else []
    kept = [r for r in rows if r["step"] <= step]
    log(f"{names.resume}: continuing {out_dir} from step {step} ({path})")
    return ResumePoint(path, step, kept, recorded)


def save_checkpoint(ckpt_dir: str, step: int, params: Any, config: Any) -> str:
    """Write Brax's checkpoint of ``step`` to ``ckpt_dir/<step:012d>`` whole or not at all.

    Brax writes it into a hidden staging folder (orbax's noise contained, ``rzjax.noise``),
    beside the network config Brax's PPO ``load_policy`` reads (``write_ppo_network_config``);
    the finished folder is then renamed into place, replacing an older one of that step or a
    link planted under its name (never followed). A failure (a full disk) removes the staging
    folder and raises ``CheckpointWriteError``; the checkpoints already there stay as they were.
    """
    from brax.training import checkpoint as brax_ckpt

    os.makedirs(ckpt_dir, exist_ok=True)
    final = os.path.join(ckpt_dir, f"{step:012d}")
    staging = tempfile.mkdtemp(prefix=f".staging-{step:012d}-", dir=ckpt_dir)
    try:
        with noise.contained():
            brax_ckpt.save(staging, step, params, config)
        write_ppo_network_config(os.path.join(staging, f"{step:012d}"))
        remove(final)
        os.replace(os.path.join(staging, f"{step:012d}"), final)
    except Exception as e:  # orbax and tensorstore raise many types for a failed write
        raise CheckpointWriteError(f"cannot write the checkpoint of step {step} to {ckpt_dir} "
                                   f"({failure_reason(e)})") from e
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return final


def write_ppo_network_config(path: str) -> None:
    """Write, into checkpoint folder ``path``, the network config Brax's PPO ``load_policy``
    reads: Brax's generic ``config.json`` without the ``None`` kernel-init keys its loader
    cannot read back."""
    with open(os.path.join(path, "config.json"), encoding="utf-8") as f:
        saved = json.load(f)
    kwargs = saved.get("network_factory_kwargs", {})
    for key in _INIT_KEYS:
        if kwargs.get(key) is None:
            kwargs.pop(key, None)
    atomic.write_json(os.path.join(path, BRAX_PPO_CONFIG), saved)


def failure_reason(e: BaseException) -> str:
    """A short reason for a failed write: the OS's words when any part of the error has them."""
    if isinstance(e, OSError) and e.strerror:
        return e.strerror
    text = " ".join(str(e).split())
    for words in ("No space left on device", "Disk quota exceeded", "Permission denied",
                  "Read-only file system"):
        if words in text:
            return words
    return f"{type(e).__name__}: {text[:200]}"
