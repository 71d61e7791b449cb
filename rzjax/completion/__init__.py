"""Completion-sense benchmark (Reward-Zero §4.1): do potentials rise with task completion?

Four layers from the command line to the physics, each importing only the ones below it:

1. ``cli`` — flags, validation, one-line errors.
2. ``report`` (report.md, CSV, JSON) and ``figures`` (PNGs) write a result; ``benchmark`` runs
   one: episodes -> embeddings (``scoring``) -> potentials and metrics.
3. ``episodes`` — the paper episodes rendered from stored keyframe states, or live episodes;
   ``scoring`` and ``summary`` (counts, bootstrap CIs, table rows) beside it.
4. ``rollout`` (the in-graph oracle rollout), ``episode_store`` (the ``.npz`` files),
   ``methods``, ``metrics`` and ``paper`` (what the paper states, quoted).
"""

from rzjax.completion.metrics import EPSILON, EpisodeMetrics, episode_metrics

__all__ = ["EPSILON", "EpisodeMetrics", "episode_metrics"]
