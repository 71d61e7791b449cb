"""The benchmark report: markdown (report.md) and CSV/JSON tables, paper rows quoted beside ours.

Every function takes a ``benchmark.BenchResult``; the rows come from ``summary``, so the
markdown and the CSV files show the same numbers.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rzjax.completion import paper
from rzjax.completion.summary import (
    METRICS,
    QUOTED,
    counts_rows,
    fmt,
    fmt_ms,
    measured_label,
    ref_key,
    row_label,
    seeded_rows,
    specificity,
)

if TYPE_CHECKING:  # type hints only: the benchmark layer sits beside this one
    from rzjax.completion.benchmark import BenchResult

__all__ = ["markdown_report", "write_tables"]


def _md_counts_table(res: BenchResult, scores, with_quoted: bool, distr=None) -> list[str]:
    head = (
        "| Method | Source | FTA | J+ | Mono (episodes) | Rising pairs | Spearman ρ "
        "| Latency / frame |"
    )
    sep = "|---|---|---|---|---|---|---|---|"
    if distr is not None:
        head += " Goal-specific J |"
        sep += "---|"
    lines = [head, sep]
    if with_quoted:
        for r in paper.PAPER_ROWS:
            lines.append(
                f"| {r.method} | {QUOTED} | {r.fta}/{paper.PAPER_TRANSITIONS} | "
                f"{r.jump}/{paper.PAPER_EPISODES} | {r.mono}/{paper.PAPER_EPISODES} | n/a | n/a | "
                f"{r.latency} |"
            )
    for r in counts_rows(res, scores):
        rho = fmt(r["rho"]) + (f" ({r['rho_undefined']} undef.)" if r["rho_undefined"] else "")
        line = (
            f"| {row_label(res, r['method'])} | {measured_label(res)} | "
            f"{r['fta_hits']}/{r['n_transitions']} | {r['jump']}/{r['n_episodes']} | "
            f"{r['mono']}/{r['n_episodes']} | "
            f"{fmt(r['rising'])} | {rho} | {fmt_ms(r['latency_ms'] / 1e3)} |"
        )
        if distr is not None:
            line += f" {specificity(distr[r['method']], scores[r['method']])}/{r['n_episodes']} |"
        lines.append(line)
    if not any(m.kind == "caption" for m in res.methods):
        lines.append(
            "| Caption -> text-embedding cosine | not run: no captioner configured "
            "(`--captioner module:function`) | – | – | – | – | – | – |" + (" – |" if distr else "")
        )
    return lines


def _md_seeded_table(res: BenchResult, scores, distr=None) -> list[str]:
    rows = seeded_rows(res, scores)
    ref = ref_key(res)
    names = list(METRICS)
    head = "| Method | " + " | ".join(names) + f" | Δfta vs {ref} [95% CI] |"
    sep = "|---" * (len(names) + 2) + "|"
    if distr is not None:
        head += " Goal-specific J |"
        sep += "---|"
    lines = [head, sep]
    for m in res.methods:
        cells = []
        delta = "reference"
        for name in names:
            r = next(r for r in rows if r["method"] == m.key and r["metric"] == name)
            cells.append(
                f"{fmt(r['mean'])} ± {fmt(r['std'])} [{fmt(r['ci_low'])}, {fmt(r['ci_high'])}]"
            )
            if name == "fta" and m.key != ref:
                delta = (
                    f"{r['delta_mean']:+.2f} [{fmt(r['delta_ci_low'])}, {fmt(r['delta_ci_high'])}]"
                )
        line = f"| {row_label(res, m.key)} | " + " | ".join(cells) + f" | {delta} |"
        if distr is not None:
            line += f" {specificity(distr[m.key], scores[m.key])}/{len(scores[m.key])} |"
        lines.append(line)
    return lines


def _md_per_task(res: BenchResult, scores) -> list[str]:
    keys = [m.key for m in res.methods]
    lines = ["| Task | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
    for t in res.tasks:
        cells = [fmt(np.mean([s.metrics.fta for s in scores[k] if s.task == t])) for k in keys]
        lines.append(f"| {t} | " + " | ".join(cells) + " |")
    return lines


def markdown_report(res: BenchResult) -> str:
    """The whole report as markdown."""
    c = res.config
    ref = ref_key(res)
    fake = "RANDOM WEIGHTS" in res.clip_label
    L = ["# Completion-sense mini benchmark (Reward-Zero §4.1) — rzjax", ""]
    L.append(
        f"- Image/text model: **{res.clip_label}**"
        + (
            " — these numbers say nothing about CLIP; they only exercise the pipeline."
            if fake
            else ""
        )
    )
    L.append(
        f"- Device: {res.device}; frames: MJX oracle rollouts rendered {c.width}×{c.height} "
        "by the rzjax renderer from each task's camera; R = Φ(s_t+1) − Φ(s_t), "
        f"ε = {c.eps:g}."
    )
    L.append(
        f"- Tasks: {', '.join(res.tasks)}"
        + (
            ""
            if len(res.tasks) == 5
            else f" (paper uses 5; missing: "
            f"{', '.join(t for t in paper.PAPER_TASK_NAMES if t not in res.tasks)})"
        )
    )
    for t, why in res.missing_tasks.items():
        L.append(f"- Task {t} not run: {why}")
    L.append("- Goals: " + "; ".join(f'{t}: "{g}"' for t, g in res.goals.items()))
    L.append(
        "- VLM-RM baseline prompts: " + "; ".join(f'{t}: "{b}"' for t, b in res.baselines.items())
    )
    L.append(f"- Rejected (unsuccessful) oracle seeds: {res.rejected}")
    L.append("- Wall time: " + ", ".join(f"{k} {v:.1f}s" for k, v in res.timings.items()))
    n_ep = len(res.paper_episodes)
    n_tr = sum(len(e.stages) - 1 for e in res.paper_episodes)
    L += ["", f"## Paper benchmark ({n_ep} episodes × 4 keyframes, {n_tr} forward transitions)", ""]
    L += _md_counts_table(res, res.paper, with_quoted=True)
    if ref is not None:
        r = next(r for r in counts_rows(res, res.paper) if r["method"] == ref)
        q = paper.PAPER_ROWS[-1]
        rate = r["fta_hits"] / r["n_transitions"]
        L += [
            "",
            f"Against the paper's {q.method} (quoted): FTA {r['fta_hits']}/{r['n_transitions']}"
            f" vs {q.fta}/18 (ratio of rates {rate / (q.fta / 18):.2f}),"
            f" J+ {r['jump']}/{r['n_episodes']} vs {q.jump}/6,"
            f" Mono {r['mono']}/{r['n_episodes']} vs {q.mono}/6,"
            f" latency {fmt_ms(r['latency_ms'] / 1e3)} vs ~5 ms (ratio "
            f"{r['latency_ms'] / 1e3 / paper.PAPER_LATENCY_CLIP_S:.2f}; different GPU).",
        ]
    L += [
        "",
        "### Keyframes",
        "",
        f"| Task | Seed | Progress at keyframes | Control steps | Φ ({ref}) |",
        "|---|---|---|---|---|",
    ]
    for e, s in zip(res.paper_episodes, res.paper[ref] if ref else [None] * n_ep, strict=True):
        phi = ", ".join(f"{p:.4f}" for p in s.potentials) if s else "n/a"
        L.append(
            f"| {e.task} | {e.seed} | {', '.join(f'{p:.3f}' for p in e.progress)} | "
            f"{', '.join(f'{x:g}' for x in e.steps)} | {phi} |"
        )
    if res.paper_distractor:
        L += [
            "",
            "## Distractor goals (paper episodes; a good reward should not rise)",
            "",
            "Goal of each task replaced by: "
            + "; ".join(f'{t} → "{g}"' for t, g in res.distractors.items()),
            "Goal-specific J: episodes whose 0→100 % reward is larger with the true goal.",
            "",
        ]
        L += _md_counts_table(res, res.paper_distractor, with_quoted=False, distr=res.paper)
    if res.seeded:
        n = len(next(iter(res.seeded.values())))
        L += [
            "",
            f"## Seeded variant ({c.seeds} seeds per task × {c.n_seeded_stages} stages, "
            f"{n} episodes): mean ± std [stratified bootstrap 95% CI of the mean]",
            "",
        ]
        L += _md_seeded_table(res, res.seeded)
        L += ["", "Per-task mean FTA (seeded):", ""] + _md_per_task(res, res.seeded)
    if res.seeded_distractor:
        L += ["", "## Seeded distractor variant", ""]
        L += _md_seeded_table(res, res.seeded_distractor, distr=res.seeded)
    return "\n".join(L) + "\n"


def write_tables(res: BenchResult, out: Path) -> dict[str, Path]:
    """Write report.md, table.csv, seeded.csv, episodes.csv and summary.json under ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        k: out / v
        for k, v in dict(
            md="report.md",
            table="table.csv",
            seeded="seeded.csv",
            episodes="episodes.csv",
            json="summary.json",
        ).items()
    }
    paths["md"].write_text(markdown_report(res))
    source = measured_label(res)
    with paths["table"].open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "variant",
                "method",
                "label",
                "source",
                "clip",
                "fta_hits",
                "n_transitions",
                "jump",
                "mono",
                "n_episodes",
                "rising",
                "rho",
                "rho_undefined",
                "latency_ms",
            ]
        )
        for r in paper.PAPER_ROWS:
            w.writerow(
                [
                    "paper",
                    "quoted",
                    r.method,
                    QUOTED,
                    "ViT-B/32 (OpenAI)" if "CLIP" in r.method else "Qwen2.5-VL-3B + MiniLM",
                    r.fta,
                    18,
                    r.jump,
                    r.mono,
                    6,
                    "",
                    "",
                    "",
                    r.latency,
                ]
            )
        for variant, sc in (("paper", res.paper), ("paper_distractor", res.paper_distractor)):
            for r in counts_rows(res, sc) if sc else []:
                w.writerow(
                    [
                        variant,
                        r["method"],
                        r["label"],
                        source,
                        res.clip_label,
                        r["fta_hits"],
                        r["n_transitions"],
                        r["jump"],
                        r["mono"],
                        r["n_episodes"],
                        f"{r['rising']:.4f}",
                        f"{r['rho']:.4f}",
                        r["rho_undefined"],
                        f"{r['latency_ms']:.3f}",
                    ]
                )
    with paths["seeded"].open("w", newline="") as f:
        w = csv.writer(f)
        cols = [
            "method",
            "metric",
            "mean",
            "std",
            "ci_low",
            "ci_high",
            "n",
            "delta_mean",
            "delta_ci_low",
            "delta_ci_high",
        ]
        w.writerow(["variant", "source", "clip", *cols])
        for variant, sc in (("seeded", res.seeded), ("seeded_distractor", res.seeded_distractor)):
            for r in seeded_rows(res, sc) if sc else []:
                w.writerow([variant, source, res.clip_label, *(r[k] for k in cols)])
    with paths["episodes"].open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["variant", "method", "task", "seed", "goal", "stage", "progress", "potential"])
        for variant, sc in (
            ("paper", res.paper),
            ("paper_distractor", res.paper_distractor),
            ("seeded", res.seeded),
            ("seeded_distractor", res.seeded_distractor),
        ):
            for key, rows in sc.items():
                for s in rows:
                    for st, p, phi in zip(s.stages, s.progress, s.potentials, strict=True):
                        w.writerow(
                            [
                                variant,
                                key,
                                s.task,
                                s.seed,
                                s.goal,
                                f"{st:.2f}",
                                f"{p:.4f}",
                                f"{phi:.6f}",
                            ]
                        )
    summary = dict(
        clip=res.clip_label,
        device=res.device,
        tasks=list(res.tasks),
        goals=res.goals,
        distractors=res.distractors,
        baselines=res.baselines,
        rejected=res.rejected,
        timings=res.timings,
        latency_ms={k: v * 1e3 for k, v in res.latency_s.items()},
        paper=counts_rows(res, res.paper),
        paper_quoted=[r.__dict__ for r in paper.PAPER_ROWS],
        keyframes=[
            dict(task=e.task, seed=e.seed, progress=e.progress.tolist(), steps=e.steps.tolist())
            for e in res.paper_episodes
        ],
    )
    paths["json"].write_text(json.dumps(summary, indent=1, default=float))
    return paths
