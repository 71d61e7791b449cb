"""Reward-Zero: CLIP-based language potentials, completion-sense shaping, Brax wrapper."""

from rzjax.reward.config import RewardZeroConfig
from rzjax.reward.embedder import RANDOM_FIXTURE_LABEL, ClipEmbedder, Embedder, as_embedder
from rzjax.reward.potentials import (
    caption_potential,
    clip_direct_potential,
    cosine,
    ensemble_embedding,
    l2_normalize,
    vlmrm_potential,
)
from rzjax.reward.shaping import activation, combine_rewards, completion_reward, hold
from rzjax.reward.wrapper import (
    METRIC_KEYS,
    RewardZeroWrapper,
    TextEmbeddings,
    embed_text_once,
    make_wrap_env_fn,
    strip_reward_zero,
    wrap_for_training,
)

__all__ = [
    "METRIC_KEYS",
    "RANDOM_FIXTURE_LABEL",
    "ClipEmbedder",
    "Embedder",
    "RewardZeroConfig",
    "RewardZeroWrapper",
    "TextEmbeddings",
    "activation",
    "as_embedder",
    "caption_potential",
    "clip_direct_potential",
    "combine_rewards",
    "completion_reward",
    "cosine",
    "embed_text_once",
    "ensemble_embedding",
    "hold",
    "l2_normalize",
    "make_wrap_env_fn",
    "strip_reward_zero",
    "vlmrm_potential",
    "wrap_for_training",
]
