"""PNG plots: learning curves, training dynamics, and dense vs dense+zero comparisons.

Every figure is saved atomically (``rzjax.atomic``): a link planted under a plot's name is
replaced, never written through.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from rzjax.atomic import atomic_path

CURVE_KEYS = ("eval/success_once", "eval/success_at_end", "eval/return")
# Brax PPO loss-side metrics (losses.py) and their rollout-side companions.
DYNAMICS_PREFIXES = ("training/", "episode/")


class _FigureFactory:
    """pyplot-like ``subplots``/``close`` on bare Figures, so the caller's backend is untouched."""

    @staticmethod
    def subplots(nrows=1, ncols=1, *, figsize=None, squeeze=True):
        from matplotlib.figure import Figure

        fig = Figure(figsize=figsize)
        return fig, fig.subplots(nrows, ncols, squeeze=squeeze)

    @staticmethod
    def close(fig) -> None:
        del fig


def _plt() -> _FigureFactory:
    # Not pyplot: matplotlib.use("Agg") would switch a notebook's inline backend off.
    return _FigureFactory()


def _series(rows: Sequence[dict], key: str) -> tuple[np.ndarray, np.ndarray]:
    pts = [(r["step"], r[key]) for r in rows if key in r and np.isfinite(r[key])]
    if not pts:
        return np.zeros(0), np.zeros(0)
    x, y = zip(*pts, strict=True)
    return np.asarray(x), np.asarray(y)


def _grid(n: int):
    cols = min(4, max(1, n))
    return (n + cols - 1) // cols, cols


def plot_run(rows: Sequence[dict], out_dir: str, title: str) -> list[str]:
    """Learning curves + one panel per training/episode metric; returns the PNG paths."""
    plt = _plt()
    paths = []
    groups = {
        "learning_curves.png": [k for k in CURVE_KEYS if any(k in r for r in rows)],
        "training_dynamics.png": sorted(
            {k for r in rows for k in r if k.startswith(DYNAMICS_PREFIXES)}
            - {"training/walltime", "episode/sps"}
        ),
    }
    for fname, keys in groups.items():
        if not keys:
            continue
        nr, nc = _grid(len(keys))
        fig, axes = plt.subplots(nr, nc, figsize=(4 * nc, 3 * nr), squeeze=False)
        for ax, key in zip(axes.flat, keys, strict=False):
            x, y = _series(rows, key)
            ax.plot(x, y, marker="o", ms=3)
            ax.set_title(key, fontsize=9)
            ax.set_xlabel("env steps")
        for ax in list(axes.flat)[len(keys):]:
            ax.axis("off")
        fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        path = os.path.join(out_dir, fname)
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=100, format="png")
        plt.close(fig)
        paths.append(path)
    return paths


def mean_std_curve(runs: Sequence[Sequence[dict]], key: str):
    """Mean and std over runs of ``key``, on the union of steps (forward-filled per run)."""
    series = [s for s in (_series(r, key) for r in runs) if len(s[0])]
    if not series:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    steps = np.unique(np.concatenate([s[0] for s in series]))
    ys = []
    for x, y in series:
        idx = np.clip(np.searchsorted(x, steps, side="right") - 1, 0, len(y) - 1)
        ys.append(y[idx])
    ys = np.stack(ys)
    return steps, ys.mean(0), ys.std(0)


def plot_compare(groups: dict[str, Sequence[Sequence[dict]]], path: str, title: str,
                 keys: Sequence[str] | None = None) -> str:
    """One figure, one panel per metric, mean +- std band per group (e.g. dense, dense+zero)."""
    plt = _plt()
    if keys is None:
        present = {k for runs in groups.values() for r in runs for row in r for k in row}
        keys = [k for k in CURVE_KEYS if k in present]
        keys += sorted(k for k in present if k.startswith("training/") and k.endswith("loss"))
        keys += [k for k in ("training/kl_mean", "episode/sum_reward") if k in present]
    nr, nc = _grid(len(keys))
    fig, axes = plt.subplots(nr, nc, figsize=(4.5 * nc, 3.2 * nr), squeeze=False)
    for ax, key in zip(axes.flat, keys, strict=False):
        for name, runs in groups.items():
            x, m, s = mean_std_curve(runs, key)
            if not len(x):
                continue
            (line,) = ax.plot(x, m, label=f"{name} (n={len(runs)})")
            ax.fill_between(x, m - s, m + s, color=line.get_color(), alpha=0.2)
        ax.set_title(key, fontsize=9)
        ax.set_xlabel("env steps")
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    if len(keys):
        axes.flat[0].legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format=os.path.splitext(path)[1][1:] or "png")
    plt.close(fig)
    return path
