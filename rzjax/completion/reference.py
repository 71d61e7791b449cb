"""Reference start and goal states of an rzjax task, from its stored paper episodes.

A relative completion threshold (``RewardZeroConfig(tau_mode="relative")``) needs the
potential's rise from an episode's start to its goal. For the tasks of the completion-sense
benchmark that rise is measured on the same successful oracle episodes the benchmark scores:
their 0 % keyframe (the reset state) and their 100 % keyframe (success, progress >= 0.97).
The states are rendered later by the reward's own render function, so the frames match the
training frames (resolution, shadows).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rzjax.completion import episode_store as store
from rzjax.completion.episodes import keyframe_data, stored_fingerprint, task_fingerprint
from rzjax.completion.paper import TASK_ORDER

__all__ = ["reference_states"]


def reference_states(name: str, env: Any, path: Path | None = None) -> tuple[Any, Any]:
    """(start, goal) ``mjx.Data`` batches of task ``name``'s stored paper episodes.

    ``env`` is the task as trained; episodes stored for another model or config are refused
    (``StaleEpisodesError``), as is a task without stored episodes (``MissingEpisodesError``).
    """
    if name not in TASK_ORDER:
        raise store.MissingEpisodesError(
            f"only the completion-sense tasks ({', '.join(TASK_ORDER)}) have stored episodes")
    entry = store.read_store(path or store.default_store_path(), name,
                             stored_fingerprint(task_fingerprint(name, env)))
    states = [ep["states"] for ep in entry["episodes"]]
    fields = states[0].keys()

    def pick(index: int) -> Any:
        return keyframe_data(env, {f: np.stack([s[f][index] for s in states]) for f in fields})

    return pick(0), pick(-1)
