"""Brax PPO settings as one frozen value (``PPOConfig``).

The defaults are ManiSkill 3's ``examples/baselines/ppo/ppo.py`` defaults (gamma 0.8, GAE lambda
0.9, lr 3e-4, clip 0.2, max grad norm 0.5, vf coef 0.5, entropy 0, 32 minibatches, actor and
critic MLPs 3x256); the tuned settings of every task are in ``rzjax.tasks.registry``.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

from rzjax.validate import above, at_least, between, check_fields, each, fail, one_of

ACTIVATIONS = ("swish", "tanh", "relu", "elu")
DISTRIBUTIONS = ("tanh_normal", "normal")
NOISE_STD_TYPES = ("scalar", "log")


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """Brax ``ppo.train`` keyword arguments we set (plus network sizes and eval envs)."""

    num_timesteps: int = 10_000_000
    num_envs: int = 1024
    unroll_length: int = 16
    num_minibatches: int = 32
    num_updates_per_batch: int = 8
    batch_size: int | None = None  # None: num_envs // num_minibatches (one rollout per update)
    discounting: float = 0.8
    gae_lambda: float = 0.9
    learning_rate: float = 3e-4
    entropy_cost: float = 0.0
    clipping_epsilon: float = 0.2
    max_grad_norm: float | None = 0.5
    vf_loss_coefficient: float = 0.5
    normalize_observations: bool = True
    reward_scaling: float = 1.0
    num_evals: int = 20
    num_eval_envs: int = 16
    policy_hidden: tuple[int, ...] = (256, 256, 256)
    value_hidden: tuple[int, ...] = (256, 256, 256)
    # Resample every env's initial state this many times per epoch (Brax's
    # ``num_resets_per_eval``); 0 replays each env's first initial state after every episode.
    num_resets_per_eval: int = 0
    bootstrap_on_timeout: bool = False
    # Policy head (Brax ``make_ppo_networks``): "tanh_normal" with a state-dependent softplus
    # std (Brax's default) or "normal" with a learned state-independent std (ManiSkill's).
    distribution: str = "tanh_normal"
    noise_std_type: str = "scalar"
    init_noise_std: float = 1.0
    activation: str = "swish"

    @property
    def resolved_batch_size(self) -> int:
        """``batch_size``, derived when unset."""
        if self.batch_size is not None:
            return self.batch_size
        return max(1, self.num_envs // self.num_minibatches)

    @property
    def env_steps_per_update(self) -> int:
        """Env steps collected per PPO training step."""
        return self.resolved_batch_size * self.num_minibatches * self.unroll_length

    def network_factory(self) -> Callable:
        """Brax's ``make_ppo_networks`` with this config's sizes, head and activation."""
        from flax import linen

        from rzjax import quiet_imports

        with quiet_imports.quiet():  # mujoco.mjx's import notices (via brax)
            from brax.training.agents.ppo import networks as ppo_networks

        kwargs: dict = dict(policy_hidden_layer_sizes=self.policy_hidden,
                            value_hidden_layer_sizes=self.value_hidden)
        if self.activation != "swish":  # Brax's default; passed only when changed
            kwargs["activation"] = getattr(linen, self.activation)
        if self.distribution != "tanh_normal":
            kwargs.update(distribution_type=self.distribution,
                          noise_std_type=self.noise_std_type,
                          init_noise_std=self.init_noise_std)
        return functools.partial(ppo_networks.make_ppo_networks, **kwargs)

    def __post_init__(self):
        check_fields(self, RULES)
        bs, mb, n = self.resolved_batch_size, self.num_minibatches, self.num_envs
        if (bs * mb) % n:
            fail(
                self, "num_envs",
                f"batch_size*num_minibatches = {bs}*{mb} = {bs * mb} must be a multiple of "
                f"num_envs = {n} (Brax collects whole rollouts of all envs); pick num_envs as a "
                f"multiple of num_minibatches, or set batch_size / num_minibatches")

    def validate(self, device_count: int = 1) -> None:
        """Raise ValueError naming the problem if Brax would reject these settings on
        ``device_count`` devices (every other check runs when the config is built)."""
        if self.num_envs % device_count:
            fail(self, "num_envs",
                          f"must be divisible by the {device_count} devices")

    def trained_steps(self, start: int = 0) -> int:
        """The env step Brax's ``ppo.train`` really ends at, going from ``start`` to
        ``num_timesteps``: it trains whole epochs, so it rounds the remaining steps up to
        ``epochs * k * steps_per_epoch_unit`` (``epoch_steps``)."""
        remaining = max(self.num_timesteps - start, 0)
        epochs, unit = self._epochs_and_unit()
        per_epoch = -(-remaining // (epochs * unit))  # Brax's np.ceil, in integers
        return start + epochs * per_epoch * unit

    def epoch_steps(self, start: int = 0) -> int:
        """Env steps of one of Brax's epochs (evaluation to evaluation) from ``start``."""
        epochs, _ = self._epochs_and_unit()
        return (self.trained_steps(start) - start) // epochs

    def rounding_note(self, start: int = 0) -> str | None:
        """One line saying how Brax rounds the steps from ``start`` up, or None if it does not."""
        end = self.trained_steps(start)
        if end == self.num_timesteps:
            return None
        epochs, _ = self._epochs_and_unit()
        return (f"Brax trains whole epochs: num_timesteps {self.num_timesteps} becomes {end} "
                f"({epochs} epochs of {self.epoch_steps(start)} env steps"
                f"{f' from step {start}' if start else ''}); the records state {end}")

    def _epochs_and_unit(self) -> tuple[int, int]:
        # brax/training/agents/ppo/train.py: num_evals_after_init epochs, each of
        # ceil(steps / (epochs * env_step_per_training_step * resets)) training steps
        return max(self.num_evals - 1, 1), \
            self.env_steps_per_update * max(self.num_resets_per_eval, 1)

    def brax_kwargs(self) -> dict:
        """The ``ppo.train`` keyword arguments (no env, wrappers or callbacks)."""
        return dict(
            num_timesteps=self.num_timesteps, num_envs=self.num_envs,
            unroll_length=self.unroll_length, num_minibatches=self.num_minibatches,
            num_updates_per_batch=self.num_updates_per_batch,
            batch_size=self.resolved_batch_size, discounting=self.discounting,
            gae_lambda=self.gae_lambda, learning_rate=self.learning_rate,
            entropy_cost=self.entropy_cost, clipping_epsilon=self.clipping_epsilon,
            max_grad_norm=self.max_grad_norm, vf_loss_coefficient=self.vf_loss_coefficient,
            normalize_observations=self.normalize_observations,
            reward_scaling=self.reward_scaling, num_evals=self.num_evals,
            num_resets_per_eval=self.num_resets_per_eval,
            bootstrap_on_timeout=self.bootstrap_on_timeout,
        )


# What every field allows beyond its type (rzjax.validate; tests keep the table complete).
RULES = {
    "num_timesteps": at_least(1),
    "num_envs": at_least(1),
    "unroll_length": at_least(1),
    "num_minibatches": at_least(1),
    "num_updates_per_batch": at_least(1),
    "batch_size": at_least(1),
    "discounting": between(0, 1),
    "gae_lambda": between(0, 1),
    "learning_rate": above(0),
    "entropy_cost": at_least(0),
    "clipping_epsilon": above(0),
    "max_grad_norm": above(0),
    "vf_loss_coefficient": at_least(0),
    "reward_scaling": above(0),
    "num_evals": at_least(2),  # the initial evaluation + at least one epoch
    "num_eval_envs": at_least(1),
    "policy_hidden": each(at_least(1)),
    "value_hidden": each(at_least(1)),
    "num_resets_per_eval": at_least(0),
    "distribution": one_of(DISTRIBUTIONS),
    "noise_std_type": one_of(NOISE_STD_TYPES),
    "init_noise_std": above(0),
    "activation": one_of(ACTIVATIONS),
}
