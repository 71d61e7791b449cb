"""The relative completion threshold's goal reference, measured once on the host.

``tau_mode="relative"`` reads the bonus's tau and k on Phi_hat = (Phi - Phi(s0)) / tau_span
(``rzjax.reward.shaping.threshold``). The oracle's span is known: oracle_goal - oracle_start.
A CLIP potential's span is measured here from reference episodes, each a start state s0_i and a
goal state g_i, rendered with the reward's own render function and embedded by its own
embedder, scored by the potential training uses (s0_i is the episode's first frame):

    tau_span = mean_i [Phi(g_i; s0_i) - Phi(s0_i; s0_i)]

e.g. for CLIP-direct Phi(g; s0) = alpha cos(f_I(g), f_T(goal)) - (1 - alpha) cos(f_I(g), f_I(s0)).
A span <= 0 (the potential does not rise from start to goal) is refused: no threshold in its
range then separates the start from the goal.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import jax
import numpy as np

if TYPE_CHECKING:
    from rzjax.reward.reward_zero import RewardZero

__all__ = ["measure_span", "span_of_potentials"]


def span_of_potentials(phi_start: Any, phi_goal: Any) -> float:
    """Mean rise Phi(goal) - Phi(start) over reference episodes; ValueError unless it is > 0."""
    start = np.asarray(phi_start, np.float64).reshape(-1)
    goal = np.asarray(phi_goal, np.float64).reshape(-1)
    if start.shape != goal.shape or start.size == 0:
        raise ValueError(f"reference potentials: {start.size} start and {goal.size} goal values "
                         "(need one of each per reference episode)")
    span = float(np.mean(goal - start))
    if not (math.isfinite(span) and span > 0):
        raise ValueError(
            f"tau_span: the potential's mean rise from start to goal over {start.size} reference "
            f"episode(s) is {span:.4g} (start {np.round(start, 4).tolist()}, goal "
            f"{np.round(goal, 4).tolist()}); it must be > 0 for tau_mode='relative': check the "
            "goal sentence and the model, or use tau_mode='absolute'")
    return span


def measure_span(rz: RewardZero, start_states: Any, goal_states: Any) -> float:
    """tau_span of ``rz``'s CLIP potential from batched physics states (leading axis: episode).

    The states are what ``rz.render_fn`` renders (an rzjax task's ``mjx.Data``); start i and
    goal i belong to the same episode.
    """
    from rzjax.reward.wrapper import embed_physics, potential_of_embeddings

    if not rz.config.uses_clip:
        raise ValueError("measure_span is for CLIP potentials; the oracle's span is "
                         "oracle_goal - oracle_start")

    def potentials(start, goal):
        e0 = embed_physics(rz, start)
        eg = embed_physics(rz, goal)
        return potential_of_embeddings(rz, e0, e0), potential_of_embeddings(rz, eg, e0)

    phi_start, phi_goal = jax.jit(potentials)(start_states, goal_states)
    return span_of_potentials(phi_start, phi_goal)
