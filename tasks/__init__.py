"""The five ManiSkill tasks re-expressed in MJX (installed as ``rzjax.tasks``)."""

from rzjax.tasks.registry import default_config, make, names, task_class

__all__ = ["default_config", "make", "names", "task_class"]
