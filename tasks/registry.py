"""Task registry: ``make(name, **overrides)`` with validated overrides."""

from __future__ import annotations

import dataclasses
import importlib
from typing import Any

from rzjax.registry import task_targets
from rzjax.validate import check_known, field_names

# name -> "module:Class", from the one table of env names (rzjax/registry.py); modules are
# imported lazily so importing the registry is cheap.
_TASKS: dict[str, str] = task_targets()


def names() -> list[str]:
    """Names accepted by ``make``."""
    return sorted(_TASKS)


def task_class(name: str) -> type:
    """The task class registered under ``name``."""
    if name not in _TASKS:
        raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(names())}")
    module, cls = _TASKS[name].split(":")
    return getattr(importlib.import_module(module), cls)


def default_config(name: str) -> Any:
    """The default frozen config of task ``name``."""
    return task_class(name).config_class()


def make(name: str, **overrides: Any):
    """Build task ``name``; keyword overrides replace fields of its config (typos raise).

    It also readies JAX for Brax's trainers (``rzjax.brax_compat.install``): the task trains
    with a plain ``brax.training.agents.ppo.train`` too.
    """
    from rzjax import brax_compat

    brax_compat.install()
    cls = task_class(name)
    base = cls.config_class()
    check_known(overrides, field_names(cls.config_class), "override(s)", f" for task {name!r}")
    return cls(dataclasses.replace(base, **overrides))
