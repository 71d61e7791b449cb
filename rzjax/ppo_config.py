"""Brax PPO settings as one frozen value (``PPOConfig``).

The defaults are ManiSkill 3's ``examples/baselines/ppo/ppo.py`` defaults (gamma 0.8, GAE lambda
0.9, lr 3e-4, clip 0.2, max grad norm 0.5, vf coef 0.5, entropy 0, 32 minibatches, actor and
critic MLPs 3x256); the tuned settings of every task are in ``rzjax.registry``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable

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

    def validate(self, device_count: int = 1) -> None:
        """Raise ValueError naming the problem if Brax would reject these settings."""
        for name, value, valid in (("activation", self.activation, ACTIVATIONS),
                                   ("distribution", self.distribution, DISTRIBUTIONS),
                                   ("noise_std_type", self.noise_std_type, NOISE_STD_TYPES)):
            if value not in valid:
                raise ValueError(f"{name}={value!r} is not one of {', '.join(valid)}")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise ValueError(f"{f.name}={v} must be a finite number")
        if self.num_resets_per_eval < 0:
            raise ValueError(f"num_resets_per_eval={self.num_resets_per_eval} must be >= 0")
        bs, mb, n = self.resolved_batch_size, self.num_minibatches, self.num_envs
        if min(n, mb, bs, self.unroll_length, self.num_updates_per_batch) < 1:
            raise ValueError("num_envs, num_minibatches, batch_size, unroll_length and "
                             "num_updates_per_batch must all be >= 1")
        if (bs * mb) % n:
            raise ValueError(
                f"batch_size*num_minibatches = {bs}*{mb} = {bs * mb} must be a multiple of "
                f"num_envs = {n} (Brax collects whole rollouts of all envs); pick num_envs as a "
                f"multiple of num_minibatches, or set batch_size / num_minibatches"
            )
        if n % device_count:
            raise ValueError(f"num_envs = {n} must be divisible by the {device_count} devices")
        if self.num_evals < 2:
            raise ValueError(f"num_evals = {self.num_evals} must be >= 2 (initial + >= 1 epoch)")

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

