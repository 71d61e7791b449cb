"""CSV / JSON tables of a benchmark run (and the markdown report file)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from rzjax.completion import paper
from rzjax.completion.markdown import markdown_report
from rzjax.completion.rows import QUOTED, counts_rows, measured_label, seeded_rows
from rzjax.completion.runner import BenchResult

__all__ = ["markdown_report", "write_tables"]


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
