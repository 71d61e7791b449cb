"""The five ManiSkill tasks re-expressed in MJX and the point_mass toy (installed as
``rzjax.tasks``); their one table of names, builder and tuned PPO settings is ``registry``."""

from rzjax import quiet_imports

with quiet_imports.quiet():  # brax imports mujoco.mjx, which prints optional-backend notices
    from rzjax.tasks.base import Oracle, oracle
    from rzjax.tasks.registry import (
        default_config,
        make,
        make_config,
        names,
        ppo_config,
        task_class,
    )

__all__ = ["Oracle", "default_config", "make", "make_config", "names", "oracle", "ppo_config",
           "task_class"]
