"""Summaries of per-episode metrics: paper-style counts, mean ± std, bootstrap CIs, table rows.

The report writers (markdown and CSV) build their rows here, so both show the same numbers.
Functions that take ``res`` read only ``res.methods``, ``res.latency_s``, ``res.config.n_boot``,
``res.clip_label`` and ``res.device`` of a ``benchmark.BenchResult``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from rzjax.completion.metrics import EpisodeMetrics

if TYPE_CHECKING:  # type hints only: the benchmark layer sits above this module
    from rzjax.completion.benchmark import BenchResult
    from rzjax.completion.scoring import EpisodeScore

__all__ = [
    "METRICS",
    "QUOTED",
    "Counts",
    "Metric",
    "SeededSummary",
    "bootstrap_mean_ci",
    "counts",
    "counts_rows",
    "fmt",
    "fmt_ms",
    "measured_label",
    "metric_matrix",
    "metric_value",
    "ref_key",
    "row_label",
    "seeded_rows",
    "seeded_summary",
    "specificity",
]

QUOTED = "quoted (paper Tab. 2; ManiSkill frames; A30 GPU)"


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
def measured_label(res: BenchResult) -> str:
    """Source label of our rows: frames, model (random fixtures say so), device."""
    return f"measured (rzjax MJX frames; {res.clip_label}; {res.device})"


def fmt_ms(seconds: float) -> str:
    """Seconds as milliseconds with 2 decimals."""
    return f"{seconds * 1e3:.2f} ms"


def fmt(x: float, nd: int = 2) -> str:
    """Number with ``nd`` decimals, or n/a for None/NaN."""
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{nd}f}"


def ref_key(res: BenchResult) -> str | None:
    """Key of the highlighted (paper) method, the reference of paired deltas."""
    hi = [m.key for m in res.methods if m.highlight]
    return hi[0] if hi else None


def row_label(res: BenchResult, key: str) -> str:
    """Row label of method ``key``, bold when it is the paper's configuration."""
    m = next(m for m in res.methods if m.key == key)
    return f"**{m.label}**" if m.highlight else m.label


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
