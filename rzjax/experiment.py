"""What one training run is: ``ExperimentConfig`` in, ``TrainResult`` out, ``Callback`` hooks.

``rzjax.train.train(config, callbacks) -> TrainResult`` is the one training path; the CLI,
the benchmarks, the notebooks and the tests all build an ``ExperimentConfig`` and call it.
Logging, checkpoints, progress bars and plots are callbacks (``rzjax.callbacks``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, NamedTuple

from rzjax import validate
from rzjax.clip.config import DEFAULT_MODEL, model_names
from rzjax.ppo_config import PPOConfig

if TYPE_CHECKING:  # at run time imported where used: the rzjax.reward package imports brax
    from rzjax.reward.config import RewardZeroConfig

# Seeds are PRNG keys and name run folders: non-negative, at most int32's maximum.
MAX_SEED = 2**31 - 1

__all__ = ["Callback", "ExperimentConfig", "RunInfo", "TrainResult",
           "experiment"]


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    """One PPO run: task (+ config overrides), PPO settings, reward, CLIP name and seed.

    Attributes:
      task: an env name (``rzjax.tasks.names()``: the five tasks and the point_mass toy),
        or a label of your own env passed to ``train(..., env=...)``.
      task_overrides: ``(field, value)`` pairs replacing fields of the task's config.
      ppo: Brax PPO settings; None (the default) takes the task's tuned ones
        (``rzjax.tasks.ppo_config(task)``). A task without tuned settings (your own env
        passed to ``train(..., env=...)``) needs an explicit ``ppo``.
      reward: the Reward-Zero config, or None (the default) for the env's dense reward alone:
        nothing scores frames unless you ask. Its ``mode`` says whether Reward-Zero is added to
        the dense reward ("dense+zero") or replaces it ("zero"). (``python -m rzjax.train``,
        a tool for the method, defaults to "dense+zero" instead; ``--reward dense`` for this.)
      clip: the CLIP model whose embeddings score frames (``rzjax.clip.model_names()``; only
        used when ``reward`` needs CLIP).
      goal: goal sentences (a prompt ensemble); empty = the task's own goal.
      seed: the PPO seed (network init, env sampling); evaluation keys derive from it.
      final_eval_envs: episodes of the evaluation after training.
      train_metrics: log the training episodes' metrics (one host callback per PPO update).
      evaluate: evaluate the policy after every epoch and at the end (off for throughput runs:
        rows then carry training metrics only and ``final_eval`` is empty).
      max_devices: use at most this many local devices (None = all).
    """

    task: str = "push_cube"
    ppo: PPOConfig | None = None
    reward: RewardZeroConfig | None = None
    clip: str = DEFAULT_MODEL
    goal: tuple[str, ...] = ()
    seed: int = 0
    task_overrides: tuple[tuple[str, Any], ...] = ()
    final_eval_envs: int = 64
    train_metrics: bool = True
    evaluate: bool = True
    max_devices: int | None = None

    def __post_init__(self):
        from rzjax.reward.config import RewardZeroConfig
        from rzjax.tasks import registry  # at run time: the tasks import brax and mujoco

        if self.ppo is None and isinstance(self.task, str):
            try:  # the task's own tuned settings, never another task's
                tuned = registry.ppo_config(self.task)
            except ValueError as e:
                raise validate.ConfigError(f"{e}; pass ppo=PPOConfig(...) for a task without "
                                           "tuned PPO settings") from None
            object.__setattr__(self, "ppo", tuned)
        validate.check_fields(self, RULES, namespace={"RewardZeroConfig": RewardZeroConfig})
        names = [name for name, _ in self.task_overrides]
        if len(set(names)) != len(names):
            validate.fail(self, "task_overrides", "must name each field once")
        if self.task_overrides and self.task in registry.names():
            registry.make_config(self.task, **dict(self.task_overrides))  # before any build

    @property
    def reward_mode(self) -> str:
        """"dense" (no Reward-Zero), "dense+zero" or "zero" (``rzjax.reward.config.mode_of``)."""
        from rzjax.reward.config import mode_of

        return mode_of(self.reward)

    @property
    def uses_clip(self) -> bool:
        """Whether the reward needs CLIP weights."""
        return self.reward is not None and self.reward.uses_clip

    def replace(self, **changes) -> ExperimentConfig:
        """A copy with ``changes`` (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)


def experiment(task: str = ExperimentConfig.task, reward: str = "dense", *,
               seed: int = ExperimentConfig.seed, reward_config: RewardZeroConfig | None = None,
               clip: str = ExperimentConfig.clip, goal: tuple[str, ...] = ExperimentConfig.goal,
               task_overrides: Mapping[str, Any] | None = None,
               final_eval_envs: int = ExperimentConfig.final_eval_envs,
               train_metrics: bool = ExperimentConfig.train_metrics,
               evaluate: bool = ExperimentConfig.evaluate, **ppo_overrides) -> ExperimentConfig:
    """An ``ExperimentConfig`` from the task's tuned PPO config plus keyword overrides.

    ``reward`` is a mode (``rzjax.reward.config.REWARD_MODES``: "dense", "zero",
    "dense+zero"); for the Reward-Zero modes ``reward_config`` (default ``RewardZeroConfig()``)
    gets that mode (``rzjax.reward.config.config_for_mode``). The other defaults are
    ``ExperimentConfig``'s; ``reward`` defaults to "dense", as ``ExperimentConfig.reward=None``
    does: no reward model unless you ask for one.
    """
    from rzjax.reward.config import config_for_mode
    from rzjax.tasks.registry import ppo_config

    return ExperimentConfig(
        task=task, ppo=ppo_config(task, **ppo_overrides),
        reward=config_for_mode(reward, reward_config), clip=clip,
        goal=tuple(goal), seed=seed, task_overrides=tuple(sorted((task_overrides or {}).items())),
        final_eval_envs=final_eval_envs, train_metrics=train_metrics, evaluate=evaluate)


# What every field allows beyond its type (rzjax.validate; tests keep the table complete).
RULES = {
    "task": validate.Rule("a non-empty name", lambda v: bool(v.strip())),
    "clip": validate.one_of(model_names()),
    "goal": validate.each(validate.SENTENCE),
    "seed": validate.between(0, MAX_SEED),
    "task_overrides": validate.Rule(
        "(field name, value) pairs", lambda v: all(isinstance(n, str) and n for n, _ in v)),
    "final_eval_envs": validate.at_least(1),
    "max_devices": validate.at_least(1),
}


class TrainResult(NamedTuple):
    """What ``train`` returns (Brax's ``ppo.train`` triple plus the final evaluation)."""

    make_policy: Callable  # make_policy(params, deterministic=True) -> policy(obs, key)
    params: Any  # (normalizer, policy, value) parameters
    metrics: list[dict[str, float]]  # one row per evaluation, "step" first
    final_eval: dict[str, float]  # success_once, success_at_end, return (+ _std), wall_s


@dataclasses.dataclass(frozen=True)
class RunInfo:
    """What ``Callback.on_start`` learns about a run before it trains."""

    config: ExperimentConfig
    env: Any  # the unshaped env (what evaluation runs)
    reward_model: str  # the reward-model label (``rzjax.reward.describe``)
    network_factory: Callable  # Brax's PPO network factory (``config.ppo.network_factory()``)
    episode_length: int
    start_step: int = 0  # the step training resumes from (0: a fresh run)
    restore: str | None = None  # the checkpoint it resumes from
    # The env step training ends at: Brax trains whole epochs, so num_timesteps rounded up
    # (``PPOConfig.trained_steps``); None: not known (a RunInfo built by hand).
    end_step: int | None = None
    reward_config: Any = None  # the RewardZeroConfig as built (a relative tau's span filled in)
    # The reward scores frames with random CLIP weights (a test fixture, ``rzjax.clip.
    # has_random_weights``): its success means nothing. A fact, never read back from the label.
    random_weights: bool = False

    @property
    def tag(self) -> str:
        """The run's one-line name in logs and plot titles."""
        c = self.config
        return f"{c.task} {c.reward_mode} seed={c.seed} reward_model={self.reward_model}"


class Callback:
    """Hooks of one training run; override what you need (all are no-ops here).

    ``on_start`` gets the ``RunInfo`` (config, env, reward-model label, the step training
    resumes from); ``on_eval`` every evaluation row (``row['step']``, eval and training
    metrics); ``on_params`` the parameters after each epoch (for checkpoints), always after
    that epoch's row; ``on_end`` the ``TrainResult``.
    """

    def on_start(self, run: RunInfo) -> None:
        """Called once before training."""

    def on_eval(self, row: dict[str, float]) -> None:
        """Called with every evaluation row."""

    def on_params(self, step: int, params: Any) -> None:
        """Called with the parameters after every epoch (step > 0)."""

    def on_end(self, result: TrainResult) -> None:
        """Called once with the result."""
