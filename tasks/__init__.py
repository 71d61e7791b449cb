"""The five ManiSkill tasks re-expressed in MJX (installed as ``rzjax.tasks``)."""

from rzjax import quiet_imports

with quiet_imports.quiet():  # brax imports mujoco.mjx, which prints optional-backend notices
    from rzjax.tasks.base import Oracle, oracle
    from rzjax.tasks.registry import default_config, make, names, task_class

__all__ = ["Oracle", "default_config", "make", "names", "oracle", "task_class"]
