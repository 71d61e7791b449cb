"""Completion-sense metrics (Reward-Zero §4.1): per episode, summed and bootstrapped (host).

Every per-episode function takes the potentials of one episode's keyframes ordered by
increasing completion. The reward of a transition is the potential difference
``R(s_t, s_{t+1}) = Φ(s_{t+1}) − Φ(s_t)`` (undiscounted shaping, as in the paper's table).

The summaries (paper-style counts, mean ± std, stratified bootstrap CIs) and the rows of the
report tables are built here, so the markdown and the CSV files show the same numbers. Functions
that take ``res`` read only ``res.methods``, ``res.latency_s``, ``res.config.n_boot``,
``res.clip_label`` and ``res.device`` of a ``benchmark.BenchResult``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # type hints only: the benchmark and evaluator sit above this module
    from rzjax.completion.benchmark import BenchResult
    from rzjax.completion.evaluator import EpisodeScore

EPSILON = 0.001  # the paper's FTA / J+ threshold

__all__ = [
    "EPSILON",
    "METRICS",
    "Counts",
    "EpisodeMetrics",
    "Metric",
    "SeededSummary",
    "bootstrap_mean_ci",
    "counts",
    "counts_rows",
    "episode_metrics",
    "forward_rewards",
    "forward_transition_hits",
    "jump_positive",
    "metric_matrix",
    "metric_value",
    "ref_key",
    "rising_pair_fraction",
    "seeded_rows",
    "seeded_summary",
    "specificity",
    "spearman",
    "strictly_monotonic",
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


@dataclasses.dataclass(frozen=True)
class Metric:
    """One per-episode scalar metric summarised in the seeded variant."""

    description: str
    value: Callable[[EpisodeMetrics], float]


# The one table of metric names: column names in seeded.csv and the report, in this order.
METRICS: dict[str, Metric] = {
    "fta": Metric("fraction of forward transitions with R > eps", lambda m: m.fta),
    "jump": Metric("J+ (first->last reward > eps), 0/1", lambda m: float(m.jump)),
    "mono": Metric("episode strictly rising, 0/1", lambda m: float(m.monotonic)),
    "rising": Metric("fraction of rising consecutive pairs", lambda m: m.rising_fraction),
    "rho": Metric("Spearman rho(completion, potential)", lambda m: m.rho),
}


def metric_value(m: EpisodeMetrics, name: str) -> float:
    """One per-episode metric by its ``METRICS`` name."""
    if name not in METRICS:
        raise ValueError(f"unknown metric {name!r}; valid: {list(METRICS)}")
    return float(METRICS[name].value(m))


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
        name: np.array([metric_value(m, name) for m in episodes], dtype=np.float64)
        for name in METRICS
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


# -- rows of the report tables ------------------------------------------------------------
def ref_key(res: BenchResult) -> str | None:
    """Key of the highlighted (paper) method, the reference of paired deltas."""
    hi = [m.key for m in res.methods if m.highlight]
    return hi[0] if hi else None


def counts_rows(res: BenchResult, scores: dict[str, list[EpisodeScore]]) -> list[dict]:
    """Paper-style totals (FTA x/N, J+, Mono, rising, rho, latency) per method."""
    rows = []
    for m in res.methods:
        c = counts([s.metrics for s in scores[m.key]])
        rows.append(
            dict(
                method=m.key,
                label=m.label,
                fta_hits=c.fta_hits,
                n_transitions=c.n_transitions,
                jump=c.jump,
                mono=c.mono,
                n_episodes=c.n_episodes,
                rising=c.rising_fraction,
                rho=c.rho,
                rho_undefined=c.rho_undefined,
                latency_ms=res.latency_s[m.key] * 1e3,
            )
        )
    return rows


def specificity(true: list[EpisodeScore], distr: list[EpisodeScore]) -> int:
    """Episodes whose first->last reward is larger with the true goal than with the distractor."""
    return sum(
        int(a.metrics.jump_reward > b.metrics.jump_reward) for a, b in zip(true, distr, strict=True)
    )


def seeded_rows(res: BenchResult, scores: dict[str, list[EpisodeScore]]) -> list[dict]:
    """mean/std/CI per method and metric, with the paired delta to the reference."""
    ref = ref_key(res)
    rows = []
    for m in res.methods:
        eps = scores[m.key]
        strata = [s.task for s in eps]
        summ = seeded_summary([s.metrics for s in eps], strata, n_boot=res.config.n_boot)
        for name, s in summ.items():
            row = dict(
                method=m.key,
                metric=name,
                mean=s.mean,
                std=s.std,
                ci_low=s.ci_low,
                ci_high=s.ci_high,
                n=s.n,
                delta_mean=math.nan,
                delta_ci_low=math.nan,
                delta_ci_high=math.nan,
            )
            if ref is not None and m.key != ref:
                a = np.array([metric_value(x.metrics, name) for x in eps])
                b = np.array([metric_value(x.metrics, name) for x in scores[ref]])
                d = a - b  # paired: same episodes, same frames
                lo, hi = bootstrap_mean_ci(d, strata, n_boot=res.config.n_boot)
                row.update(delta_mean=float(np.nanmean(d)), delta_ci_low=lo, delta_ci_high=hi)
            rows.append(row)
    return rows
