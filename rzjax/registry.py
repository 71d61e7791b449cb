"""Every env name rzjax trains on, in one table: what builds it and its tuned PPO settings.

``names()`` is what ``python -m rzjax.train --task`` accepts, ``make(name, **overrides)`` builds
the env and ``ppo_config(name, **overrides)`` gives its PPO settings. The five rzjax tasks are
built by ``rzjax.tasks.make`` (which reads its classes from here); ``point_mass`` is the toy
fixture ``rzjax.reward.toy.PointMass`` (Euler physics, compiles in seconds on a CPU).

PPO settings start from ManiSkill's PPO baselines: ManiSkill 3's
``examples/baselines/ppo/ppo.py`` defaults (``PPOConfig``'s defaults) and the official
``baselines.sh`` runs (num_envs, num_steps = our ``unroll_length``, 8 update epochs, per-task
gamma / lambda). ManiSkill takes one rollout of ``num_steps`` from every env per update, so
``batch_size * num_minibatches = num_envs``. Total steps default to the README "tested example"
budgets where they exist (tuned for wall time), else the baselines' totals.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
from typing import Any, NamedTuple

from rzjax.ppo_config import PPOConfig
from rzjax.validate import check_known, field_names

__all__ = ["check_overrides", "make", "names", "ppo_config", "task_targets", "toy_class",
           "toy_defaults"]


class _Entry(NamedTuple):
    target: str  # "module:Class" of the env
    ppo: PPOConfig  # tuned PPO settings
    task: bool = True  # one of rzjax.tasks (built from its frozen config), else a toy fixture
    defaults: tuple[tuple[str, Any], ...] = ()  # keyword arguments a toy is built with


_ENVS: dict[str, _Entry] = {
    # baselines.sh: 4096 envs, num_steps 4, 8 epochs, 32 mb (50M); README example: 2M steps.
    # Fresh initial states every epoch, as ManiSkill resamples every episode (what it gains:
    # docs/training.md, "PPO hyperparameters").
    "push_cube": _Entry(
        "rzjax.tasks.push_cube:PushCube",
        PPOConfig(num_timesteps=2_000_000, num_envs=4096, unroll_length=4, num_resets_per_eval=1),
    ),
    # baselines.sh: 4096 envs, num_steps 16; examples.sh: 25M steps.
    "stack_cube": _Entry(
        "rzjax.tasks.stack_cube:StackCube",
        PPOConfig(num_timesteps=25_000_000, num_envs=4096, unroll_length=16),
    ),
    # baselines.sh: 2048 envs, num_steps 16, gamma 0.97, lambda 0.95, 75M steps.
    "peg_insertion": _Entry(
        "rzjax.tasks.peg_insertion:PegInsertion",
        PPOConfig(
            num_timesteps=75_000_000,
            num_envs=2048,
            unroll_length=16,
            discounting=0.97,
            gae_lambda=0.95,
        ),
    ),
    # baselines.sh: 1024 envs, num_steps 16; examples.sh: 10M steps.
    "open_drawer": _Entry(
        "rzjax.tasks.open_drawer:OpenDrawer",
        PPOConfig(num_timesteps=10_000_000, num_envs=1024, unroll_length=16),
    ),
    # baselines.sh: 4096 envs, num_steps 16, gamma 0.99, lambda 0.95; examples.sh: 25M steps.
    "anymal_reach": _Entry(
        "rzjax.tasks.anymal_reach:AnymalReach",
        PPOConfig(
            num_timesteps=25_000_000,
            num_envs=4096,
            unroll_length=16,
            discounting=0.99,
            gae_lambda=0.95,
        ),
    ),
    # The CLI and test fixture (not a ManiSkill task).
    "point_mass": _Entry(
        "rzjax.reward.toy:PointMass",
        PPOConfig(
            num_timesteps=200_000,
            num_envs=256,
            unroll_length=10,
            num_minibatches=8,
            num_updates_per_batch=4,
        ),
        task=False,
        defaults=(("physics", "euler"),),
    ),
}


def names() -> list[str]:
    """Every env name training accepts (the five tasks and the point_mass toy)."""
    return sorted(_ENVS)


def _entry(name: str) -> _Entry:
    if name not in _ENVS:
        raise ValueError(f"unknown env {name!r}; valid: {', '.join(names())}")
    return _ENVS[name]


def task_targets() -> dict[str, str]:
    """``{task name: "module:Class"}`` of the rzjax tasks (``rzjax.tasks.make`` builds them)."""
    return {name: e.target for name, e in _ENVS.items() if e.task}


def toy_class(name: str) -> type:
    """The class of a toy env (one that is not an rzjax task, e.g. point_mass)."""
    entry = _entry(name)
    if entry.task:
        raise ValueError(f"{name!r} is an rzjax task (rzjax.tasks.task_class), not a toy")
    module, cls = entry.target.split(":")
    return getattr(importlib.import_module(module), cls)


def toy_defaults(name: str) -> dict[str, Any]:
    """The keyword arguments a toy env is built with: its constructor's defaults, then ours."""
    params = inspect.signature(toy_class(name)).parameters.values()
    return {**{p.name: p.default for p in params if p.default is not p.empty},
            **dict(_entry(name).defaults)}


def make(name: str, **overrides: Any) -> Any:
    """The env ``name``; keyword overrides replace fields of a task's config (typos raise).

    Like ``rzjax.tasks.make``, it readies JAX for Brax's trainers (``rzjax.brax_compat``), so
    the env also trains with a plain ``brax.training.agents.ppo.train``.
    """
    from rzjax import brax_compat

    brax_compat.install()
    entry = _entry(name)
    if entry.task:
        from rzjax import tasks

        return tasks.make(name, **overrides)
    return toy_class(name)(**{**dict(entry.defaults), **overrides})


def check_overrides(name: str, overrides: dict[str, Any]) -> None:
    """Raise ValueError naming the problem if ``make(name, **overrides)`` would refuse them:
    an unknown field, or a value the task's config does not allow (checked without building
    the env; a toy's overrides are checked against its constructor's parameters)."""
    entry = _entry(name)
    if entry.task:
        from rzjax.tasks import registry as task_registry

        cls = task_registry.task_class(name)
        check_known(overrides, field_names(cls.config_class), "override(s)", f" for task {name!r}")
        dataclasses.replace(cls.config_class(), **overrides)  # checks every field's value
        return
    module, cls_name = entry.target.split(":")
    params = inspect.signature(getattr(importlib.import_module(module), cls_name)).parameters
    check_known(overrides, params, "override(s)", f" for {name!r}")


def ppo_config(name: str, **overrides: Any) -> PPOConfig:
    """The tuned PPO config of ``name`` with keyword overrides (unknown name/field: ValueError)."""
    if name not in _ENVS:
        raise ValueError(f"no PPO config for task {name!r}; valid: {', '.join(names())}")
    check_known(overrides, field_names(PPOConfig), "PPO field(s)")
    return dataclasses.replace(_ENVS[name].ppo, **overrides)
