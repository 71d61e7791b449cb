"""The completion bonus's activation sigma against Phi, absolute vs relative tau (one figure).

Drawn with ``rzjax.reward.shaping`` (the functions training uses) over two potential ranges:
CLIP-direct's (an episode from Phi(s0) = -0.15 to a goal at +0.05, so tau_span = 0.2) and the
oracle's (progress, 0 -> 1). Both thresholds use the paper's tau = 0.7 and k = 10.

    python bench/bonus_activation.py                  # writes docs/reward/bonus_activation.png
    python bench/bonus_activation.py --out /tmp/a.png
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

DEFAULT_OUT = os.path.join(os.path.dirname(__file__), "..", "docs", "reward",
                           "bonus_activation.png")
# (title, Phi(s0), Phi(goal), x range): CLIP-direct's range as the synthetic episode.
RANGES = (("CLIP-direct's range: Φ(s₀) = −0.15, goal +0.05", -0.15, 0.05, (-0.3, 0.2)),
          ("the oracle's range: progress 0 → 1", 0.0, 1.0, (-0.1, 1.1)))


def sigma(phi: np.ndarray, phi0: float, span: float, mode: str) -> np.ndarray:
    """sigma(k (Phi_hat - tau)) with the default config's tau and k (``shaping.threshold``)."""
    from rzjax.reward import RewardZeroConfig, shaping

    cfg = RewardZeroConfig()
    tau, k = shaping.threshold(np.float32(phi0), tau_mode=mode, tau=cfg.tau, k=cfg.k,
                               span=span if mode == "relative" else None)
    return np.asarray(shaping.activation(phi, tau, k), np.float64)


def plot(path: str) -> str:
    """Write the two-panel figure to ``path`` (atomically); returns the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from rzjax.atomic import atomic_path
    from rzjax.reward import RewardZeroConfig

    cfg = RewardZeroConfig()
    fig = Figure(figsize=(10, 3.6), dpi=110)
    FigureCanvasAgg(fig)
    for i, (title, start, goal, (lo, hi)) in enumerate(RANGES):
        ax = fig.add_subplot(1, 2, i + 1)
        phi = np.linspace(lo, hi, 400)
        span = goal - start
        for mode, style in (("absolute", "-"), ("relative", "--")):
            s = sigma(phi, start, span, mode)
            at = sigma(np.array([start, goal]), start, span, mode)
            label = (f"{mode} τ: σ = {at[0]:.4f} at start, {at[1]:.4f} at goal")
            ax.plot(phi, s, style, lw=2, label=label)
        for x, name in ((start, "Φ(s₀)"), (goal, "goal")):
            ax.axvline(x, color="grey", lw=0.8, ls=":")
            ax.text(x, 1.02, name, ha="center", fontsize=8, color="grey")
        ax.set_xlim(lo, hi)
        ax.set_ylim(-0.02, 1.08)
        ax.set_xlabel("Φ(s)")
        ax.set_ylabel(f"σ(k (Φ̂ − τ)),  τ = {cfg.tau:g}, k = {cfg.k:g}")
        ax.set_title(title, fontsize=10, pad=14)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, 0.93))
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp)
    return path


def main(argv: list[str] | None = None) -> int:
    """CLI entry point."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=DEFAULT_OUT, help="PNG to write")
    args = p.parse_args(argv)
    print(plot(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
