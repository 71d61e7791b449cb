"""Completion-sense benchmark (Reward-Zero §4.1): do potentials rise with task completion?

Four layers from the command line to the physics, each importing only the ones below it:

1. ``cli`` — flags, validation, one-line errors.
2. ``report`` writes a result (report.md, CSV, JSON, PNG figures); ``benchmark`` runs one:
   episodes -> embeddings and potentials (``evaluator``) -> metrics.
3. ``episodes`` — the paper episodes rendered from stored keyframe states, or live episodes;
   ``evaluator`` (methods, embeddings, scores) and ``metrics`` (per-episode metrics, counts,
   bootstrap CIs, table rows) beside it.
4. ``rollout`` (the in-graph oracle rollout), ``episode_store`` (the ``.npz`` files) and
   ``paper`` (what the paper states, quoted).
"""

from rzjax.completion.metrics import EPSILON, EpisodeMetrics, episode_metrics

__all__ = ["EPSILON", "EpisodeMetrics", "episode_metrics"]
