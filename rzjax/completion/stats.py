"""Aggregation of per-episode metrics: paper-style counts, mean ± std and bootstrap CIs."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from rzjax.completion.metrics import EpisodeMetrics

__all__ = [
    "METRIC_FIELDS",
    "Counts",
    "SeededSummary",
    "bootstrap_mean_ci",
    "counts",
    "metric_matrix",
    "seeded_summary",
]

# Per-episode scalar metrics summarised in the seeded variant (name -> EpisodeMetrics getter).
METRIC_FIELDS: dict[str, str] = {
    "fta": "fraction of forward transitions with R > eps",
    "jump": "J+ (first->last reward > eps), 0/1",
    "mono": "episode strictly rising, 0/1",
    "rising": "fraction of rising consecutive pairs",
    "rho": "Spearman rho(completion, potential)",
}


def _episode_value(m: EpisodeMetrics, name: str) -> float:
    return {
        "fta": m.fta,
        "jump": float(m.jump),
        "mono": float(m.monotonic),
        "rising": m.rising_fraction,
        "rho": m.rho,
    }[name]


@dataclasses.dataclass(frozen=True)
class Counts:
    """Paper-style totals over a set of episodes (FTA x/N, J+ x/E, Mono x/E)."""

    fta_hits: int
    n_transitions: int
    jump: int
    mono: int
    n_episodes: int
    rising_fraction: float  # mean over episodes
    rho: float  # mean over episodes where defined
    rho_undefined: int  # episodes whose potential was constant


def counts(episodes: Sequence[EpisodeMetrics]) -> Counts:
    """Sum the paper's counts over ``episodes``."""
    if not episodes:
        raise ValueError("counts() needs at least one episode")
    rhos = np.array([m.rho for m in episodes], dtype=np.float64)
    defined = np.isfinite(rhos)
    return Counts(
        fta_hits=sum(m.fta_hits for m in episodes),
        n_transitions=sum(m.n_transitions for m in episodes),
        jump=sum(int(m.jump) for m in episodes),
        mono=sum(int(m.monotonic) for m in episodes),
        n_episodes=len(episodes),
        rising_fraction=float(np.mean([m.rising_fraction for m in episodes])),
        rho=float(np.mean(rhos[defined])) if defined.any() else math.nan,
        rho_undefined=int((~defined).sum()),
    )


def metric_matrix(episodes: Sequence[EpisodeMetrics]) -> dict[str, np.ndarray]:
    """Per-episode arrays of each summarised metric (NaN where rho is undefined)."""
    return {
        name: np.array([_episode_value(m, name) for m in episodes], dtype=np.float64)
        for name in METRIC_FIELDS
    }


def bootstrap_mean_ci(
    values: np.ndarray,
    strata: Sequence[str] | None = None,
    *,
    n_boot: int = 2000,
    level: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile bootstrap CI of the mean of ``values`` (NaNs dropped).

    With ``strata`` (e.g. the task of each episode) resampling is done within each stratum,
    which keeps the per-task balance of the design fixed as in the real benchmark.
    """
    vals = np.asarray(values, dtype=np.float64)
    if vals.ndim != 1:
        raise ValueError(f"values must be 1-D, got shape {vals.shape}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    keep = np.isfinite(vals)
    labels = np.asarray(strata if strata is not None else ["_"] * len(vals))
    if labels.shape != vals.shape:
        raise ValueError(f"strata length {labels.shape} != values length {vals.shape}")
    vals, labels = vals[keep], labels[keep]
    if vals.size == 0:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    groups = [vals[labels == s] for s in np.unique(labels)]
    sums = np.zeros(n_boot)
    for g in groups:
        idx = rng.integers(0, g.size, size=(n_boot, g.size))
        sums += g[idx].sum(axis=1)
    means = sums / vals.size
    lo, hi = np.quantile(means, [(1 - level) / 2, 1 - (1 - level) / 2])
    return float(lo), float(hi)


@dataclasses.dataclass(frozen=True)
class SeededSummary:
    """mean, std and bootstrap CI of one metric over many seeded episodes."""

    metric: str
    mean: float
    std: float
    ci_low: float
    ci_high: float
    n: int


def seeded_summary(
    episodes: Sequence[EpisodeMetrics],
    strata: Sequence[str],
    *,
    n_boot: int = 2000,
    seed: int = 0,
) -> dict[str, SeededSummary]:
    """mean ± std (ddof=1) and stratified bootstrap 95 % CI of every metric."""
    if len(episodes) != len(strata):
        raise ValueError(f"{len(episodes)} episodes but {len(strata)} strata labels")
    out: dict[str, SeededSummary] = {}
    for name, vals in metric_matrix(episodes).items():
        finite = vals[np.isfinite(vals)]
        lo, hi = bootstrap_mean_ci(vals, strata, n_boot=n_boot, seed=seed)
        out[name] = SeededSummary(
            metric=name,
            mean=float(finite.mean()) if finite.size else math.nan,
            std=float(finite.std(ddof=1)) if finite.size > 1 else math.nan,
            ci_low=lo,
            ci_high=hi,
            n=int(finite.size),
        )
    return out
