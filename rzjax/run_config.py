"""A run's settings as data: ``metadata.json`` back to an ``ExperimentConfig``, and overrides.

``experiment_from_metadata(read_metadata(run_dir))`` is the config a run folder was trained
with (``python -m rzjax.train --config RUN_DIR`` repeats it; ``rzjax.load_policy`` rebuilds its
env and networks from it). ``apply_overrides`` sets any field of the PPO, task or Reward-Zero
config from ``rzjax.overrides``' ``{scope: {field: value}}``, each value checked against the
field it sets.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Mapping
from typing import Any

from rzjax.errors import UserError
from rzjax.experiment import ExperimentConfig
from rzjax.overrides import check_field
from rzjax.ppo_config import PPOConfig

__all__ = ["apply_overrides", "experiment_from_metadata", "metadata_path", "read_metadata",
           "task_settings"]


def metadata_path(path: str | os.PathLike) -> str:
    """``path/metadata.json`` for a run folder, ``path`` itself for a file."""
    path = os.fspath(path)
    return os.path.join(path, "metadata.json") if os.path.isdir(path) else path


def read_metadata(path: str | os.PathLike) -> dict[str, Any]:
    """The ``metadata.json`` of a run folder (or the file itself); UserError if unreadable."""
    file = metadata_path(path)
    try:
        with open(file, encoding="utf-8") as f:
            meta = json.load(f)
    except FileNotFoundError:
        raise UserError(f"{file} does not exist: expected a run folder (holding metadata.json) "
                        "or a metadata.json file") from None
    except (OSError, json.JSONDecodeError) as e:
        raise UserError(f"cannot read {file} ({e})") from e
    if not isinstance(meta, dict) or not {"task", "ppo"} <= set(meta):
        raise UserError(f"{file} is not an rzjax run's metadata.json (no task and ppo entries)")
    return meta


def _hashable(value: Any) -> Any:
    """JSON lists back to tuples (config values are hashable)."""
    if isinstance(value, list):
        return tuple(_hashable(v) for v in value)
    return value


def _checked(cls: type, scope: str, values: Mapping[str, Any]) -> dict[str, Any]:
    return {k: check_field(cls, scope, k, _hashable(v)) for k, v in values.items()}


def _task_field_check(task: str, field: str, value: Any) -> Any:
    """A task override checked against the config class of the env table's ``task``."""
    from rzjax import tasks

    if task not in tasks.names():
        return value  # the user's own env: its constructor checks
    return check_field(tasks.task_class(task).config_class, "task", field, value)


def experiment_from_metadata(meta: Mapping[str, Any]) -> ExperimentConfig:
    """The ``ExperimentConfig`` a ``metadata.json`` records (fields checked as overrides)."""
    from rzjax.reward.config import RewardZeroConfig

    reward = None
    if meta.get("reward_zero") is not None:
        reward = RewardZeroConfig(**_checked(RewardZeroConfig, "reward", meta["reward_zero"]))
    task = meta["task"]
    overrides = {k: _task_field_check(task, k, _hashable(v))
                 for k, v in (meta.get("task_overrides") or {}).items()}
    extra = {k: meta[k] for k in ("final_eval_envs",) if k in meta}
    return ExperimentConfig(
        task=task, ppo=PPOConfig(**_checked(PPOConfig, "ppo", meta["ppo"])), reward=reward,
        clip=meta.get("clip", ExperimentConfig.clip), goal=tuple(meta.get("goal") or ()),
        seed=int(meta.get("seed", 0)), task_overrides=tuple(sorted(overrides.items())), **extra)


def apply_overrides(config: ExperimentConfig,
                    overrides: Mapping[str, Mapping[str, Any]]) -> ExperimentConfig:
    """``config`` with ``{"ppo"|"task"|"reward": {field: value}}`` applied (each value checked).

    Reward overrides of a dense run (no Reward-Zero config) are ignored, so one set of
    overrides serves both runs of a dense vs dense + Reward-Zero comparison.
    """
    from rzjax.reward.config import RewardZeroConfig

    changes: dict[str, Any] = {}
    ppo = overrides.get("ppo") or {}
    if ppo:
        changes["ppo"] = dataclasses.replace(config.ppo, **_checked(PPOConfig, "ppo", ppo))
    reward = overrides.get("reward") or {}
    if reward and config.reward is not None:
        changes["reward"] = dataclasses.replace(
            config.reward, **_checked(RewardZeroConfig, "reward", reward))
    task = overrides.get("task") or {}
    if task:
        merged = {**dict(config.task_overrides),
                  **{k: _task_field_check(config.task, k, v) for k, v in task.items()}}
        changes["task_overrides"] = tuple(sorted(merged.items()))
    return config.replace(**changes) if changes else config


def task_settings(config: ExperimentConfig) -> dict[str, Any]:
    """The task's resolved settings: its config's fields (your own env: the overrides)."""
    from rzjax import tasks

    over = dict(config.task_overrides)
    if config.task not in tasks.names():
        return over
    return dataclasses.asdict(tasks.make_config(config.task, **over))
