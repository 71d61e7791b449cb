"""Deprecated entry points, kept as thin aliases of ``RewardZero`` until every caller moved.

``RewardZeroWrapper(env, ...)`` is ``RewardZero.create(env, ...).wrap(env)``,
``wrap_for_training(env, ...)`` is ``RewardZero.create(env, ...).wrap_for_training(env, ...)``
and ``make_wrap_env_fn(env, ...)`` is ``RewardZero.create(env, ...).wrap_env_fn()``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from typing import Any

from brax.envs.base import Env, Wrapper

from rzjax.reward.config import RewardZeroConfig
from rzjax.reward.reward_zero import RewardZero, TextEmbeddings
from rzjax.reward.wrapper import RewardZeroEnv


def _deprecated(old: str, new: str) -> None:
    warnings.warn(f"rzjax.reward.{old} is deprecated; use {new}", DeprecationWarning,
                  stacklevel=3)


class RewardZeroWrapper(RewardZeroEnv):
    """Deprecated: ``RewardZero.create(env, ...).wrap(env)``."""

    def __init__(self, env: Env, goal: str | Sequence[str] | None = None, clip: Any = None,
                 camera: Any = None, render_fn: Callable | None = None,
                 config: RewardZeroConfig = RewardZeroConfig(), *,
                 caption_fn: Callable | None = None,
                 text_embeddings: TextEmbeddings | None = None):
        _deprecated("RewardZeroWrapper", "RewardZero.create(env, clip=...).wrap(batched_env)")
        rz = RewardZero.create(env, clip=clip, config=config, goal=goal, render_fn=render_fn,
                               camera=camera, caption_fn=caption_fn,
                               text_embeddings=text_embeddings)
        super().__init__(env, rz)


def wrap_for_training(env: Env, episode_length: int = 1000, action_repeat: int = 1,
                      randomization_fn: Callable | None = None, **create_kwargs: Any) -> Wrapper:
    """Deprecated: ``RewardZero.create(env, ...).wrap_for_training(env, ...)``."""
    _deprecated("wrap_for_training",
                "RewardZero.create(env, clip=...).wrap_for_training(env, episode_length)")
    return RewardZero.create(env, **create_kwargs).wrap_for_training(
        env, episode_length, action_repeat, randomization_fn)


def make_wrap_env_fn(env: Env, **create_kwargs: Any) -> Callable[..., Wrapper]:
    """Deprecated: ``RewardZero.create(env, ...).wrap_env_fn()`` (see also ``ppo_kwargs``)."""
    _deprecated("make_wrap_env_fn",
                "RewardZero.create(env, clip=...).ppo_kwargs(env) or .wrap_env_fn()")
    return RewardZero.create(env, **create_kwargs).wrap_env_fn()
