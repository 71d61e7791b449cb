"""Row builders shared by the markdown and CSV writers (paper counts, seeded summaries)."""

from __future__ import annotations

import math

import numpy as np

from rzjax.completion.runner import BenchResult
from rzjax.completion.score import EpisodeScore
from rzjax.completion.stats import bootstrap_mean_ci, counts, seeded_summary

__all__ = [
    "QUOTED",
    "counts_rows",
    "fmt",
    "fmt_ms",
    "measured_label",
    "metric_value",
    "ref_key",
    "row_label",
    "seeded_rows",
    "specificity",
]

QUOTED = "quoted (paper Tab. 2; ManiSkill frames; A30 GPU)"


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
                a = np.array([metric_value(x, name) for x in eps])
                b = np.array([metric_value(x, name) for x in scores[ref]])
                d = a - b  # paired: same episodes, same frames
                lo, hi = bootstrap_mean_ci(d, strata, n_boot=res.config.n_boot)
                row.update(delta_mean=float(np.nanmean(d)), delta_ci_low=lo, delta_ci_high=hi)
            rows.append(row)
    return rows


def metric_value(s: EpisodeScore, name: str) -> float:
    """One per-episode metric of ``s`` by its METRIC_FIELDS name."""
    m = s.metrics
    return {
        "fta": m.fta,
        "jump": float(m.jump),
        "mono": float(m.monotonic),
        "rising": m.rising_fraction,
        "rho": m.rho,
    }[name]
