"""Reward-Zero: CLIP-based language potentials, completion-sense shaping, Brax wrapping.

``RewardZero.create(env, clip=...)`` builds the reward once; ``rz.ppo_kwargs(env)`` hands it to
``brax.training.agents.ppo.train`` (shaped training env, unshaped eval env). The pure pieces
are in ``rzjax.reward.potentials`` (Phi) and ``rzjax.reward.shaping`` (R from Phi).
"""

from rzjax import quiet_imports

with quiet_imports.quiet():  # brax imports mujoco.mjx, which prints optional-backend notices
    from rzjax.reward import calibration, potentials, shaping
    from rzjax.reward.config import RewardZeroConfig, describe
    from rzjax.reward.embedder import ClipEmbedder, Embedder
    from rzjax.reward.reward_zero import RewardZero, UnshapedEval
    from rzjax.reward.wrapper import METRIC_KEYS, RewardZeroEnv, strip_reward_zero

__all__ = [
    "METRIC_KEYS",
    "ClipEmbedder",
    "Embedder",
    "RewardZero",
    "RewardZeroConfig",
    "RewardZeroEnv",
    "UnshapedEval",
    "calibration",
    "describe",
    "potentials",
    "shaping",
    "strip_reward_zero",
]
