"""The checks every task config shares (``TaskConfig``) and each task's config class (no jit)."""

import pytest

import rzjax.tasks as tasks
from rzjax.tasks.base import MjxTask, TaskConfig
from rzjax.tasks.push_cube import PushCube
from rzjax.tasks.stack_cube import StackCubeConfig


@pytest.mark.parametrize(
    "fields, message",
    [
        ({"sim_dt": 0.0}, r"Config.sim_dt=0.0: must be a finite number > 0"),
        ({"sim_dt": -0.01}, r"Config.sim_dt=-0.01: must be a finite number > 0"),
        ({"sim_dt": 0.1}, r"Config.sim_dt=0.1: must be in \(0, ctrl_dt=0.05\]"),
        ({"sim_dt": float("nan")}, "Config.sim_dt=nan: must be a finite number > 0"),
        ({"sim_dt": 0.004}, r"sim_dt=0.004: ctrl_dt=0.05 must be a whole multiple of it"),
        ({"ctrl_dt": 0.05, "sim_dt": 0.03}, "whole multiple"),
        ({"episode_length": 0}, "Config.episode_length=0: must be an int >= 1"),
        ({"episode_length": 2.5}, "Config.episode_length=2.5: must be an int >= 1"),
    ],
)
def test_every_task_config_checks_its_time_steps(fields, message):
    with pytest.raises(ValueError, match=message):
        TaskConfig(**fields)
    for name in tasks.names(MjxTask):  # the subclasses run the same checks (before their own)
        with pytest.raises(ValueError, match=message):
            type(tasks.default_config(name))(**fields)


def test_valid_time_steps_give_whole_substeps():
    assert TaskConfig().n_substeps == 10
    assert TaskConfig(sim_dt=1 / 60).n_substeps == 3
    assert TaskConfig(sim_dt=0.0125).n_substeps == 4
    assert TaskConfig(sim_dt=0.05).n_substeps == 1


def test_task_declares_and_checks_its_config_class():
    for name in tasks.names(MjxTask):
        cls = tasks.task_class(name)
        assert issubclass(cls.config_class, TaskConfig) and cls.config_class is not TaskConfig
    with pytest.raises(TypeError, match="PushCube needs a PushCubeConfig, got StackCubeConfig"):
        PushCube(StackCubeConfig())
