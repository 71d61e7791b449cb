"""Completion-sense benchmark (Reward-Zero §4.1): do potentials rise with task completion?

Host-side orchestration around pure pieces: ``rollout`` (one jitted ``lax.scan`` oracle rollout
with in-graph keyframe selection), ``metrics`` (FTA, J+, Mono, Spearman), ``stats`` (bootstrap),
``methods``/``score`` (potentials from ``rzjax.reward.potentials``), ``tables``/``figures``.
"""

from rzjax.completion.metrics import EPSILON, EpisodeMetrics, episode_metrics

__all__ = ["EPSILON", "EpisodeMetrics", "episode_metrics"]
