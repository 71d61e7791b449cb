"""Completion-sense metrics of the Reward-Zero mini benchmark (paper §4.1), host NumPy/SciPy.

Every function takes the potentials of one episode's keyframes ordered by increasing
completion. The reward of a transition is the potential difference
``R(s_t, s_{t+1}) = Φ(s_{t+1}) − Φ(s_t)`` (undiscounted shaping, as in the paper's table).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

EPSILON = 0.001  # the paper's FTA / J+ threshold

__all__ = [
    "EPSILON",
    "EpisodeMetrics",
    "episode_metrics",
    "forward_rewards",
    "forward_transition_hits",
    "jump_positive",
    "rising_pair_fraction",
    "strictly_monotonic",
    "spearman",
]


def _as_1d(potentials: Sequence[float] | np.ndarray, name: str = "potentials") -> np.ndarray:
    arr = np.asarray(potentials, dtype=np.float64)
    if arr.ndim != 1 or arr.shape[0] < 2:
        raise ValueError(
            f"{name} must be a 1-D sequence of at least 2 values, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contain non-finite values: {arr.tolist()}")
    return arr


def forward_rewards(potentials: Sequence[float] | np.ndarray) -> np.ndarray:
    """Rewards ``Φ(s_{t+1}) − Φ(s_t)`` of the consecutive forward transitions."""
    phi = _as_1d(potentials)
    return np.diff(phi)


def forward_transition_hits(
    potentials: Sequence[float] | np.ndarray, eps: float = EPSILON
) -> np.ndarray:
    """Boolean per transition: reward strictly above ``eps`` (the paper's FTA test)."""
    return forward_rewards(potentials) > eps


def jump_positive(potentials: Sequence[float] | np.ndarray, eps: float = EPSILON) -> bool:
    """J+: the single first→last (0 %→100 %) transition has reward strictly above ``eps``."""
    phi = _as_1d(potentials)
    return bool(phi[-1] - phi[0] > eps)


def rising_pair_fraction(potentials: Sequence[float] | np.ndarray) -> float:
    """Fraction of consecutive potential pairs that strictly increase (ties count as not rising)."""
    return float(np.mean(forward_rewards(potentials) > 0.0))


def strictly_monotonic(potentials: Sequence[float] | np.ndarray) -> bool:
    """Mono (per episode): every consecutive pair strictly increases."""
    return bool(np.all(forward_rewards(potentials) > 0.0))


def spearman(completion: Sequence[float], potentials: Sequence[float] | np.ndarray) -> float:
    """Spearman ρ between completion and potential; NaN when the potential is constant.

    A constant potential has no ranking, so ρ is undefined; callers count those separately
    instead of silently treating them as 0.
    """
    from scipy.stats import spearmanr  # local: keep `import rzjax.completion` light

    c = _as_1d(completion, "completion")
    phi = _as_1d(potentials)
    if c.shape != phi.shape:
        raise ValueError(f"completion {c.shape} and potentials {phi.shape} differ in length")
    if np.all(phi == phi[0]) or np.all(c == c[0]):
        return math.nan
    return float(spearmanr(c, phi).statistic)


@dataclasses.dataclass(frozen=True)
class EpisodeMetrics:
    """All completion-sense metrics of one episode."""

    n_transitions: int
    fta_hits: int  # transitions with R > eps
    jump: bool  # J+
    monotonic: bool  # Mono (episode strictly rising)
    rising_fraction: float  # Mono (fraction of rising pairs)
    rho: float  # Spearman, NaN if undefined
    min_reward: float
    jump_reward: float

    @property
    def fta(self) -> float:
        """Fraction of forward transitions with R > eps."""
        return self.fta_hits / self.n_transitions


def episode_metrics(
    completion: Sequence[float], potentials: Sequence[float] | np.ndarray, eps: float = EPSILON
) -> EpisodeMetrics:
    """Compute every metric of one episode (keyframes ordered by increasing completion)."""
    c = _as_1d(completion, "completion")
    if np.any(np.diff(c) <= 0):
        raise ValueError(f"completion must strictly increase, got {c.tolist()}")
    phi = _as_1d(potentials)
    rewards = forward_rewards(phi)
    return EpisodeMetrics(
        n_transitions=int(rewards.shape[0]),
        fta_hits=int(np.sum(rewards > eps)),
        jump=jump_positive(phi, eps),
        monotonic=strictly_monotonic(phi),
        rising_fraction=rising_pair_fraction(phi),
        rho=spearman(c, phi),
        min_reward=float(rewards.min()),
        jump_reward=float(phi[-1] - phi[0]),
    )
