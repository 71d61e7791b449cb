"""Does the completion bonus fire on the paper episodes? Phi and sigma at every keyframe.

Reward-Zero's bonus is beta * sigma(k (Phi_hat - tau)) * (1 + max(0, dPhi)). With the paper's
absolute tau = 0.7 a CLIP-direct potential (which lives near [-0.3, 0.1]) leaves sigma ~0 on
every frame. For the reference method (CLIP-direct, alpha = 0.7, what training uses by
default) this module gives, per keyframe, Phi, sigma with the absolute tau and sigma with the
relative tau (``RewardZeroConfig(tau_mode="relative")``, tau_span measured on the task's own
paper episodes), and one line per task saying whether the bonus is inert (sigma < 0.01) at the
100 % frame. The activation is ``rzjax.reward.shaping``'s, the one training uses.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from rzjax.completion.metrics import ref_key
from rzjax.reward import shaping
from rzjax.reward.calibration import span_of_potentials

if TYPE_CHECKING:
    from rzjax.completion.benchmark import BenchResult

__all__ = ["INERT", "bonus_rows", "markdown"]

INERT = 0.01  # sigma below this at the 100 % frame: the bonus adds (almost) nothing


def _sigma(phi: np.ndarray, phi0: float, *, mode: str, tau: float, k: float,
           span: float | None) -> np.ndarray:
    t, kk = shaping.threshold(np.float32(phi0), tau_mode=mode, tau=tau, k=k, span=span)
    return np.asarray(shaping.activation(phi, t, kk), np.float64)


def bonus_rows(res: BenchResult) -> list[dict]:
    """Per task: its episodes' Phi and sigma (absolute and relative tau) at every keyframe."""
    ref = ref_key(res)
    if ref is None:
        return []
    tau, k = res.config.tau, res.config.k
    rows = []
    for task in res.tasks:
        scores = [s for s in res.paper[ref] if s.task == task]
        if not scores:
            continue
        try:
            span = span_of_potentials([s.potentials[0] for s in scores],
                                      [s.potentials[-1] for s in scores])
        except ValueError:
            span = None  # the potential does not rise: no relative threshold exists
        episodes = []
        for s in scores:
            phi = np.asarray(s.potentials, np.float64)
            ep = {"seed": int(s.seed), "stages": [float(x) for x in s.stages],
                  "potential": phi.tolist(),
                  "sigma_absolute": _sigma(phi, phi[0], mode="absolute", tau=tau, k=k,
                                           span=None).tolist(),
                  "sigma_relative": None}
            if span is not None:
                ep["sigma_relative"] = _sigma(phi, phi[0], mode="relative", tau=tau, k=k,
                                              span=span).tolist()
            episodes.append(ep)
        at_goal = max(e["sigma_absolute"][-1] for e in episodes)
        rows.append({"task": task, "method": ref, "tau": tau, "k": k, "tau_span": span,
                     "sigma_absolute_at_goal": at_goal, "inert": at_goal < INERT,
                     "episodes": episodes})
    return rows


def _task_line(r: dict) -> str:
    tau, k = r["tau"], r["k"]
    state = "**inert**" if r["inert"] else "fires"
    cmp = "<" if r["inert"] else ">="
    line = (f"- {r['task']}: the bonus {state} at the 100 % frame with the absolute τ = {tau:g} "
            f"(k = {k:g}): σ = {r['sigma_absolute_at_goal']:.4f} {cmp} {INERT:g}.")
    if r["tau_span"] is None:
        return line + (" No relative τ: Φ does not rise from 0 % to 100 % on these episodes.")
    goal = max(e["sigma_relative"][-1] for e in r["episodes"])
    start = max(e["sigma_relative"][0] for e in r["episodes"])
    return line + (f" Relative τ (tau_span = {r['tau_span']:.4f}, measured on these "
                   f"episodes): σ = {start:.4f} at 0 %, {goal:.4f} at 100 %.")


def markdown(res: BenchResult) -> list[str]:
    """The report section: a keyframe table and one inert/fires line per task."""
    rows = bonus_rows(res)
    if not rows:
        return []
    c = res.config
    lines = [
        "",
        f"### Completion bonus at the keyframes ({rows[0]['method']})",
        "",
        f"σ = σ(k (Φ̂ − τ)), τ = {c.tau:g}, k = {c.k:g}; absolute: Φ̂ = Φ (the paper's); "
        "relative: Φ̂ = (Φ − Φ(0 %)) / tau_span, tau_span = the task's mean Φ(100 %) − Φ(0 %) "
        "(`RewardZeroConfig(tau_mode=\"relative\")`, docs/reward.md).",
        "",
        "| Task | Seed | Φ at keyframes | σ, absolute τ | σ, relative τ |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        for e in r["episodes"]:
            rel = e["sigma_relative"]
            lines.append(
                f"| {r['task']} | {e['seed']} | {', '.join(f'{p:.4f}' for p in e['potential'])} "
                f"| {', '.join(f'{x:.4f}' for x in e['sigma_absolute'])} | "
                f"{', '.join(f'{x:.4f}' for x in rel) if rel else 'n/a'} |")
    lines.append("")
    lines += [_task_line(r) for r in rows]
    return lines
