"""The five ManiSkill tasks re-expressed in MJX (installed as ``rzjax.tasks``)."""

from rzjax.tasks.base import Oracle, oracle
from rzjax.tasks.registry import default_config, make, names, task_class

__all__ = ["Oracle", "default_config", "make", "names", "oracle", "task_class"]
