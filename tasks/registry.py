"""Every env name rzjax trains on, in one table: its class and its tuned PPO settings.

``names()`` is what ``python -m rzjax.train --task`` accepts (the five ManiSkill tasks and the
point_mass toy), ``make(name, **overrides)`` builds the env and ``ppo_config(name, **overrides)``
gives its PPO settings. Every env of the table is built from its frozen config (its class's
``config_class``; ``make_config`` checks the overrides), and its ``episode_length`` is that
config's field. ``names(MjxTask)`` are the five tasks (those with a scripted oracle).

PPO settings start from ManiSkill's PPO baselines: ManiSkill 3's
``examples/baselines/ppo/ppo.py`` defaults (``PPOConfig``'s defaults) and the official
``baselines.sh`` runs (num_envs, num_steps = our ``unroll_length``, 8 update epochs, per-task
gamma / lambda). ManiSkill takes one rollout of ``num_steps`` from every env per update, so
``batch_size * num_minibatches = num_envs``. Total steps default to the README "tested example"
budgets where they exist (tuned for wall time), else the baselines' totals.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

from rzjax.ppo_config import PPOConfig
from rzjax.tasks.anymal_reach import AnymalReach
from rzjax.tasks.open_drawer import OpenDrawer
from rzjax.tasks.peg_insertion import PegInsertion
from rzjax.tasks.point_mass import PointMass
from rzjax.tasks.push_cube import PushCube
from rzjax.tasks.stack_cube import StackCube
from rzjax.validate import check_known, field_names

__all__ = ["default_config", "make", "make_config", "names", "ppo_config", "task_class"]


class _Entry(NamedTuple):
    env: type  # the env class, built as env(config)
    ppo: PPOConfig  # its tuned PPO settings
    config: tuple[tuple[str, Any], ...] = ()  # its config's fields that differ from the class's


_ENVS: dict[str, _Entry] = {
    # baselines.sh: 4096 envs, num_steps 4, 8 epochs, 32 mb (50M); README example: 2M steps.
    # Fresh initial states every epoch, as ManiSkill resamples every episode (what it gains:
    # docs/training.md, "PPO hyperparameters").
    "push_cube": _Entry(
        PushCube,
        PPOConfig(num_timesteps=2_000_000, num_envs=4096, unroll_length=4, num_resets_per_eval=1),
    ),
    # baselines.sh: 4096 envs, num_steps 16; examples.sh: 25M steps.
    "stack_cube": _Entry(
        StackCube,
        PPOConfig(num_timesteps=25_000_000, num_envs=4096, unroll_length=16),
    ),
    # baselines.sh: 2048 envs, num_steps 16, gamma 0.97, lambda 0.95, 75M steps.
    "peg_insertion": _Entry(
        PegInsertion,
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
        OpenDrawer,
        PPOConfig(num_timesteps=10_000_000, num_envs=1024, unroll_length=16),
    ),
    # baselines.sh: 4096 envs, num_steps 16, gamma 0.99, lambda 0.95; examples.sh: 25M steps.
    "anymal_reach": _Entry(
        AnymalReach,
        PPOConfig(
            num_timesteps=25_000_000,
            num_envs=4096,
            unroll_length=16,
            discounting=0.99,
            gae_lambda=0.95,
        ),
    ),
    # The CLI and test fixture (not a ManiSkill task), with the physics that compiles fast.
    "point_mass": _Entry(
        PointMass,
        PPOConfig(
            num_timesteps=200_000,
            num_envs=256,
            unroll_length=10,
            num_minibatches=8,
            num_updates_per_batch=4,
        ),
        config=(("physics", "euler"),),
    ),
}


def names(kind: type | None = None) -> list[str]:
    """Every env name of the table, sorted; with ``kind``, those whose class subclasses it."""
    return sorted(n for n, e in _ENVS.items() if kind is None or issubclass(e.env, kind))


def _entry(name: str) -> _Entry:
    if name not in _ENVS:
        raise ValueError(f"unknown env {name!r}; valid: {', '.join(names())}")
    return _ENVS[name]


def task_class(name: str) -> type:
    """The env class registered under ``name``."""
    return _entry(name).env


def default_config(name: str) -> Any:
    """The frozen config ``make(name)`` builds the env from."""
    entry = _entry(name)
    return dataclasses.replace(entry.env.config_class(), **dict(entry.config))


def make_config(name: str, **overrides: Any) -> Any:
    """``default_config(name)`` with keyword overrides of its fields: an unknown field or a
    value the config does not allow raises a ValueError naming it (nothing is built)."""
    cls = task_class(name).config_class
    check_known(overrides, field_names(cls), "override(s)", f" for task {name!r}")
    return dataclasses.replace(default_config(name), **overrides)


def make(name: str, **overrides: Any) -> Any:
    """The env ``name`` built from ``make_config(name, **overrides)``.

    It also readies JAX for Brax's trainers (``rzjax.brax_compat.install``): the env trains
    with a plain ``brax.training.agents.ppo.train`` too.
    """
    from rzjax import brax_compat

    brax_compat.install()
    return task_class(name)(make_config(name, **overrides))


def ppo_config(name: str, **overrides: Any) -> PPOConfig:
    """The tuned PPO config of ``name`` with keyword overrides (unknown name/field: ValueError)."""
    if name not in _ENVS:
        raise ValueError(f"no PPO config for task {name!r}; valid: {', '.join(names())}")
    check_known(overrides, field_names(PPOConfig), "PPO field(s)")
    return dataclasses.replace(_ENVS[name].ppo, **overrides)
