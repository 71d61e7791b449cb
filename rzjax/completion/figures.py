"""Figures: keyframe grid (episodes × stages) and potential-vs-completion curves (matplotlib)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # type hints only: the benchmark layer sits beside this one
    from rzjax.completion.benchmark import BenchResult

__all__ = ["plot_keyframes", "plot_potentials", "plot_seeded", "write_figures"]


def _figure(w: float, h: float):
    # Figure + Agg canvas directly: no pyplot global state, no backend switching.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def plot_keyframes(res: BenchResult, path: Path) -> Path:
    """Grid of the paper episodes' keyframes: one row per episode, one column per stage."""
    eps = res.paper_episodes
    k = len(eps[0].stages)
    fig = _figure(2.2 * k, 2.4 * len(eps))
    for i, e in enumerate(eps):
        for j in range(k):
            ax = fig.add_subplot(len(eps), k, i * k + j + 1)
            ax.imshow(e.frames[j])
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{e.stages[j] * 100:.0f}% (progress {e.progress[j]:.2f})", fontsize=8)
            if j == 0:
                ax.set_ylabel(f"{e.task}\nseed {e.seed}", fontsize=8)
    fig.suptitle("Completion-sense keyframes (rzjax MJX renders)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    return path


def plot_potentials(res: BenchResult, path: Path) -> Path:
    """Φ vs completion for every measured method (one panel each) on the paper episodes."""
    methods = sorted(res.methods, key=lambda m: not m.highlight)
    n = len(methods)
    cols = min(n, 3)
    rows = int(np.ceil(n / cols))
    fig = _figure(4.2 * cols, 3.4 * rows)
    colours = {t: f"C{i}" for i, t in enumerate(res.tasks)}
    for i, m in enumerate(methods):
        ax = fig.add_subplot(rows, cols, i + 1)
        seen: dict[str, int] = {}
        for s in res.paper[m.key]:
            seen[s.task] = seen.get(s.task, 0) + 1
            ax.plot(
                s.stages * 100,
                s.potentials,
                marker="o",
                color=colours[s.task],
                linestyle="-" if seen[s.task] == 1 else "--",
                label=f"{s.task} (seed {s.seed})",
            )
        ax.set_title(("★ " if m.highlight else "") + m.label, fontsize=8)
        ax.set_xlabel("completion (%)", fontsize=8)
        ax.set_ylabel("Φ(s)", fontsize=8)
        ax.tick_params(labelsize=7)
        if i == 0:
            ax.legend(fontsize=6)
    fig.suptitle(f"Potential vs completion — {res.clip_label}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    return path


def plot_seeded(res: BenchResult, path: Path) -> Path:
    """Seeded variant: mean ± std of Φ − Φ(0 %) per task, true goal vs distractor goal."""
    ref = next((m.key for m in res.methods if m.highlight), res.methods[0].key)
    tasks = list(res.tasks)
    fig = _figure(3.4 * len(tasks), 3.0)
    for i, t in enumerate(tasks):
        ax = fig.add_subplot(1, len(tasks), i + 1)
        for name, sc, style in (
            ("true goal", res.seeded, "-"),
            ("distractor", res.seeded_distractor, "--"),
        ):
            rows = [s for s in sc.get(ref, []) if s.task == t]
            if not rows:
                continue
            d = np.stack([s.potentials - s.potentials[0] for s in rows])
            x = rows[0].stages * 100
            mu, sd = d.mean(0), d.std(0)
            ax.plot(x, mu, style, label=name)
            ax.fill_between(x, mu - sd, mu + sd, alpha=0.2)
        ax.set_title(f"{t} (n={sum(s.task == t for s in res.seeded.get(ref, []))})", fontsize=8)
        ax.set_xlabel("completion (%)", fontsize=8)
        ax.tick_params(labelsize=7)
        if i == 0:
            ax.set_ylabel(f"Φ − Φ(0) [{ref}]", fontsize=8)
            ax.legend(fontsize=7)
    fig.suptitle(f"Seeded variant — {res.clip_label}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    return path


def write_figures(res: BenchResult, out: Path) -> dict[str, Path]:
    """keyframes.png, potential_vs_completion.png and (seeded runs) seeded_potentials.png."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "keyframes": plot_keyframes(res, out / "keyframes.png"),
        "potentials": plot_potentials(res, out / "potential_vs_completion.png"),
    }
    if res.seeded:
        paths["seeded"] = plot_seeded(res, out / "seeded_potentials.png")
    return paths
