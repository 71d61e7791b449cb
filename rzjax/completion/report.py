"""The benchmark report: its rows, report.md, CSV/JSON tables and PNG figures.

Every function takes a ``rzjax.completion.BenchResult``. The rows (paper-style counts,
stratified bootstrap CIs, the completion bonus at the keyframes) are built here once from the
evaluator's metrics, so the markdown and the CSV/JSON files show the same numbers; the paper's
rows are quoted beside ours.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from rzjax import atomic
from rzjax.completion import BenchResult, paper
from rzjax.completion import evaluator as ev

__all__ = ["FILES", "INERT", "bonus_rows", "counts_rows", "markdown_report", "seeded_rows",
           "write_figures", "write_tables"]

QUOTED = "quoted (paper Tab. 2; ManiSkill frames; A30 GPU)"
FILES = dict(md="report.md", table="table.csv", seeded="seeded.csv", episodes="episodes.csv",
             json="summary.json")
# Columns of table.csv, seeded.csv (after variant, source, clip) and episodes.csv.
TABLE_COLUMNS = (
    "variant method label source clip fta_hits n_transitions jump mono n_episodes rising rho "
    "rho_undefined latency_ms"
)
SEEDED_COLUMNS = "method metric mean std ci_low ci_high n delta_mean delta_ci_low delta_ci_high"
EPISODE_COLUMNS = "variant method task seed goal stage progress potential"
INERT = 0.01  # sigma below this at the 100 % frame: the completion bonus adds (almost) nothing


# -- rows ---------------------------------------------------------------------------------
def counts_rows(res: BenchResult, scores: dict[str, list[ev.EpisodeScore]]) -> list[dict]:
    """Paper-style totals per method (``evaluator.counts``) with its label and latency."""
    return [dict(method=m.key, label=m.label, **ev.counts([s.metrics for s in scores[m.key]]),
                 latency_ms=res.latency_s[m.key] * 1e3) for m in res.methods]


def seeded_rows(res: BenchResult, scores: dict[str, list[ev.EpisodeScore]]) -> list[dict]:
    """mean/std/CI per method and metric, with the paired delta to the reference method."""
    ref = res.reference
    n_boot = res.config.n_boot

    def values(rows: list[ev.EpisodeScore], name: str) -> np.ndarray:
        return np.array([float(ev.METRICS[name](s.metrics)) for s in rows], dtype=np.float64)

    out = []
    for m in res.methods:
        strata = [s.task for s in scores[m.key]]
        for name in ev.METRICS:
            vals = values(scores[m.key], name)
            row = dict(method=m.key, metric=name, **ev.summarise(vals, strata, n_boot=n_boot),
                       delta_mean=math.nan, delta_ci_low=math.nan, delta_ci_high=math.nan)
            if ref is not None and m.key != ref:
                d = vals - values(scores[ref], name)  # paired: same episodes, same frames
                lo, hi = ev.bootstrap_mean_ci(d, strata, n_boot=n_boot)
                row.update(delta_mean=float(np.nanmean(d)), delta_ci_low=lo, delta_ci_high=hi)
            out.append(row)
    return out


def bonus_rows(res: BenchResult) -> list[dict]:
    """Does the completion bonus fire on the paper episodes? Per task, for the reference method
    (CLIP-direct, alpha = 0.7, what training uses by default): Phi and sigma at every keyframe
    (``evaluator.bonus_activation``) and whether the bonus is inert (sigma < ``INERT``) at the
    100 % frame with the absolute tau."""
    ref = res.reference
    if ref is None:
        return []
    tau, k = res.config.tau, res.config.k
    rows = []
    for task in res.tasks:
        scores = [s for s in res.paper[ref] if s.task == task]
        if not scores:
            continue
        phis = [np.asarray(s.potentials, np.float64) for s in scores]
        span, sigmas = ev.bonus_activation(phis, tau=tau, k=k)
        episodes = [{"seed": int(s.seed), "stages": [float(x) for x in s.stages],
                     "potential": phi.tolist(), "sigma_absolute": sa, "sigma_relative": sr}
                    for s, phi, (sa, sr) in zip(scores, phis, sigmas, strict=True)]
        at_goal = max(e["sigma_absolute"][-1] for e in episodes)
        rows.append({"task": task, "method": ref, "tau": tau, "k": k, "tau_span": span,
                     "sigma_absolute_at_goal": at_goal, "inert": at_goal < INERT,
                     "episodes": episodes})
    return rows


# -- report.md ----------------------------------------------------------------------------
def _measured(res: BenchResult) -> str:
    """Source label of our rows: frames, model (random fixtures say so), device."""
    return f"measured (rzjax MJX frames; {res.clip_label}; {res.device})"


def _fmt(x: float, nd: int = 2) -> str:
    """Number with ``nd`` decimals, or n/a for None/NaN."""
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{nd}f}"


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:.2f} ms"


def _label(res: BenchResult, key: str) -> str:
    """Row label of method ``key``, bold when it is the paper's configuration."""
    m = next(m for m in res.methods if m.key == key)
    return f"**{m.label}**" if m.highlight else m.label


def _header(head: str, sep: str, distr) -> list[str]:
    """A markdown table's two header lines, with the goal-specificity column for distractors."""
    if distr is not None:
        head, sep = head + " Goal-specific J |", sep + "---|"
    return [head, sep]


def _md_counts_table(res: BenchResult, scores, with_quoted: bool, distr=None) -> list[str]:
    head = ("| Method | Source | FTA | J+ | Mono (episodes) | Rising pairs | Spearman ρ "
            "| Latency / frame |")
    lines = _header(head, "|---|---|---|---|---|---|---|---|", distr)
    if with_quoted:
        for r in paper.PAPER_ROWS:
            lines.append(
                f"| {r.method} | {QUOTED} | {r.fta}/{paper.PAPER_TRANSITIONS} | "
                f"{r.jump}/{paper.PAPER_EPISODES} | {r.mono}/{paper.PAPER_EPISODES} | n/a | n/a | "
                f"{r.latency} |"
            )
    for r in counts_rows(res, scores):
        rho = _fmt(r["rho"]) + (f" ({r['rho_undefined']} undef.)" if r["rho_undefined"] else "")
        line = (
            f"| {_label(res, r['method'])} | {_measured(res)} | "
            f"{r['fta_hits']}/{r['n_transitions']} | {r['jump']}/{r['n_episodes']} | "
            f"{r['mono']}/{r['n_episodes']} | {_fmt(r['rising'])} | {rho} | "
            f"{_ms(r['latency_ms'] / 1e3)} |"
        )
        if distr is not None:
            spec = ev.specificity(distr[r["method"]], scores[r["method"]])
            line += f" {spec}/{r['n_episodes']} |"
        lines.append(line)
    if not any(m.kind == "caption" for m in res.methods):
        lines.append(
            "| Caption -> text-embedding cosine | not run: no captioner configured "
            "(`--captioner module:function`) | – | – | – | – | – | – |" + (" – |" if distr else "")
        )
    return lines


def _md_seeded_table(res: BenchResult, scores, distr=None) -> list[str]:
    rows = {(r["method"], r["metric"]): r for r in seeded_rows(res, scores)}
    ref = res.reference
    head = "| Method | " + " | ".join(ev.METRICS) + f" | Δfta vs {ref} [95% CI] |"
    lines = _header(head, "|---" * (len(ev.METRICS) + 2) + "|", distr)
    for m in res.methods:
        cells = [f"{_fmt(r['mean'])} ± {_fmt(r['std'])} [{_fmt(r['ci_low'])}, "
                 f"{_fmt(r['ci_high'])}]" for r in (rows[m.key, name] for name in ev.METRICS)]
        r = rows[m.key, "fta"]
        delta = "reference" if m.key == ref else (
            f"{r['delta_mean']:+.2f} [{_fmt(r['delta_ci_low'])}, {_fmt(r['delta_ci_high'])}]")
        line = f"| {_label(res, m.key)} | " + " | ".join(cells) + f" | {delta} |"
        if distr is not None:
            line += f" {ev.specificity(distr[m.key], scores[m.key])}/{len(scores[m.key])} |"
        lines.append(line)
    return lines


def _md_per_task(res: BenchResult, scores) -> list[str]:
    keys = [m.key for m in res.methods]
    lines = ["| Task | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
    for t in res.tasks:
        cells = [_fmt(np.mean([s.metrics.fta for s in scores[k] if s.task == t])) for k in keys]
        lines.append(f"| {t} | " + " | ".join(cells) + " |")
    return lines


def _md_bonus(res: BenchResult) -> list[str]:
    """The completion-bonus section: a keyframe table and one inert/fires line per task."""
    rows = bonus_rows(res)
    if not rows:
        return []
    c = res.config
    lines = [
        "", f"### Completion bonus at the keyframes ({rows[0]['method']})", "",
        f"σ = σ(k (Φ̂ − τ)), τ = {c.tau:g}, k = {c.k:g}; absolute: Φ̂ = Φ (the paper's); "
        "relative: Φ̂ = (Φ − Φ(0 %)) / tau_span, tau_span = the task's mean Φ(100 %) − Φ(0 %) "
        "(`RewardZeroConfig(tau_mode=\"relative\")`, docs/reward.md).",
        "", "| Task | Seed | Φ at keyframes | σ, absolute τ | σ, relative τ |",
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
    for r in rows:
        state, cmp = ("**inert**", "<") if r["inert"] else ("fires", ">=")
        line = (f"- {r['task']}: the bonus {state} at the 100 % frame with the absolute "
                f"τ = {r['tau']:g} (k = {r['k']:g}): σ = {r['sigma_absolute_at_goal']:.4f} "
                f"{cmp} {INERT:g}.")
        if r["tau_span"] is None:
            line += " No relative τ: Φ does not rise from 0 % to 100 % on these episodes."
        else:
            goal = max(e["sigma_relative"][-1] for e in r["episodes"])
            start = max(e["sigma_relative"][0] for e in r["episodes"])
            line += (f" Relative τ (tau_span = {r['tau_span']:.4f}, measured on these "
                     f"episodes): σ = {start:.4f} at 0 %, {goal:.4f} at 100 %.")
        lines.append(line)
    return lines


def markdown_report(res: BenchResult) -> str:
    """The whole report as markdown."""
    c, ref = res.config, res.reference
    note = " — these numbers say nothing about CLIP; they only exercise the pipeline."
    missing = ", ".join(t for t in paper.PAPER_TASK_NAMES if t not in res.tasks)
    L = [
        "# Completion-sense mini benchmark (Reward-Zero §4.1) — rzjax",
        "",
        f"- Image/text model: **{res.clip_label}**" + (note if res.random_weights else ""),
        f"- Device: {res.device}; frames: MJX oracle rollouts rendered {c.width}×{c.height} "
        "by the rzjax renderer from each task's camera; R = Φ(s_t+1) − Φ(s_t), "
        f"ε = {c.eps:g}.",
        f"- Tasks: {', '.join(res.tasks)}"
        + ("" if len(res.tasks) == 5 else f" (paper uses 5; missing: {missing})"),
        *(f"- Task {t} not run: {why}" for t, why in res.missing_tasks.items()),
        "- Goals: " + "; ".join(f'{t}: "{g}"' for t, g in res.goals.items()),
        "- VLM-RM baseline prompts: " + "; ".join(f'{t}: "{b}"' for t, b in res.baselines.items()),
        f"- Rejected (unsuccessful) oracle seeds: {res.rejected}",
        "- Wall time: " + ", ".join(f"{k} {v:.1f}s" for k, v in res.timings.items()),
    ]
    n_ep = len(res.paper_episodes)
    n_tr = sum(len(e.stages) - 1 for e in res.paper_episodes)
    L += ["", f"## Paper benchmark ({n_ep} episodes × 4 keyframes, {n_tr} forward transitions)", ""]
    L += _md_counts_table(res, res.paper, with_quoted=True)
    if ref is not None:
        r = next(r for r in counts_rows(res, res.paper) if r["method"] == ref)
        q = paper.PAPER_ROWS[-1]
        nt, ne = paper.PAPER_TRANSITIONS, paper.PAPER_EPISODES
        rate = r["fta_hits"] / r["n_transitions"]
        L += [
            "",
            f"Against the paper's {q.method} (quoted): FTA {r['fta_hits']}/{r['n_transitions']}"
            f" vs {q.fta}/{nt} (ratio of rates {rate / (q.fta / nt):.2f}),"
            f" J+ {r['jump']}/{r['n_episodes']} vs {q.jump}/{ne},"
            f" Mono {r['mono']}/{r['n_episodes']} vs {q.mono}/{ne},"
            f" latency {_ms(r['latency_ms'] / 1e3)} vs ~5 ms (ratio "
            f"{r['latency_ms'] / 1e3 / paper.PAPER_LATENCY_CLIP_S:.2f}; different GPU).",
        ]
    L += ["", "### Keyframes", "", f"| Task | Seed | Progress at keyframes | Control steps | "
          f"Φ ({ref}) |", "|---|---|---|---|---|"]
    for e, s in zip(res.paper_episodes, res.paper[ref] if ref else [None] * n_ep, strict=True):
        phi = ", ".join(f"{p:.4f}" for p in s.potentials) if s else "n/a"
        L.append(f"| {e.task} | {e.seed} | {', '.join(f'{p:.3f}' for p in e.progress)} | "
                 f"{', '.join(f'{x:g}' for x in e.steps)} | {phi} |")
    L += _md_bonus(res)
    if res.paper_distractor:
        swaps = "; ".join(f'{t} → "{g}"' for t, g in res.distractors.items())
        L += ["", "## Distractor goals (paper episodes; a good reward should not rise)", "",
              f"Goal of each task replaced by: {swaps}",
              "Goal-specific J: episodes whose 0→100 % reward is larger with the true goal.", ""]
        L += _md_counts_table(res, res.paper_distractor, with_quoted=False, distr=res.paper)
    if res.seeded:
        n = len(next(iter(res.seeded.values())))
        L += ["", f"## Seeded variant ({c.seeds} seeds per task × {c.n_seeded_stages} stages, "
              f"{n} episodes): mean ± std [stratified bootstrap 95% CI of the mean]", ""]
        L += _md_seeded_table(res, res.seeded)
        L += ["", "Per-task mean FTA (seeded):", ""] + _md_per_task(res, res.seeded)
    if res.seeded_distractor:
        L += ["", "## Seeded distractor variant", ""]
        L += _md_seeded_table(res, res.seeded_distractor, distr=res.seeded)
    return "\n".join(L) + "\n"


# -- files --------------------------------------------------------------------------------
def write_tables(res: BenchResult, out: Path) -> dict[str, Path]:
    """Write report.md, table.csv, seeded.csv, episodes.csv and summary.json under ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {k: out / v for k, v in FILES.items()}
    atomic.write_text(paths["md"], markdown_report(res))
    source = _measured(res)
    with atomic.csv_writer(paths["table"]) as w:
        w.writerow(TABLE_COLUMNS.split())
        nt, ne = paper.PAPER_TRANSITIONS, paper.PAPER_EPISODES
        for q in paper.PAPER_ROWS:
            clip = "ViT-B/32 (OpenAI)" if "CLIP" in q.method else "Qwen2.5-VL-3B + MiniLM"
            quoted = [q.method, QUOTED, clip, q.fta, nt, q.jump, q.mono, ne, "", "", ""]
            w.writerow(["paper", "quoted", *quoted, q.latency])
        for variant, sc in (("paper", res.paper), ("paper_distractor", res.paper_distractor)):
            for r in counts_rows(res, sc) if sc else []:
                w.writerow(
                    [variant, r["method"], r["label"], source, res.clip_label]
                    + [r[k] for k in ("fta_hits", "n_transitions", "jump", "mono", "n_episodes")]
                    + [f"{r['rising']:.4f}", f"{r['rho']:.4f}", r["rho_undefined"]]
                    + [f"{r['latency_ms']:.3f}"]
                )
    with atomic.csv_writer(paths["seeded"]) as w:
        cols = SEEDED_COLUMNS.split()
        w.writerow(["variant", "source", "clip", *cols])
        for variant, sc in (("seeded", res.seeded), ("seeded_distractor", res.seeded_distractor)):
            for r in seeded_rows(res, sc) if sc else []:
                w.writerow([variant, source, res.clip_label, *(r[k] for k in cols)])
    variants = dict(paper=res.paper, paper_distractor=res.paper_distractor, seeded=res.seeded,
                    seeded_distractor=res.seeded_distractor)
    with atomic.csv_writer(paths["episodes"]) as w:
        w.writerow(EPISODE_COLUMNS.split())
        for variant, sc in variants.items():
            for key, rows in sc.items():
                for s in rows:
                    for st, p, phi in zip(s.stages, s.progress, s.potentials, strict=True):
                        row = [variant, key, s.task, s.seed, s.goal]
                        w.writerow(row + [f"{st:.2f}", f"{p:.4f}", f"{phi:.6f}"])
    keyframes = [dict(task=e.task, seed=e.seed, progress=e.progress.tolist(),
                      steps=e.steps.tolist()) for e in res.paper_episodes]
    summary = dict(
        clip=res.clip_label, device=res.device, tasks=list(res.tasks), goals=res.goals,
        distractors=res.distractors, baselines=res.baselines, rejected=res.rejected,
        timings=res.timings, latency_ms={k: v * 1e3 for k, v in res.latency_s.items()},
        paper=counts_rows(res, res.paper), paper_quoted=[r.__dict__ for r in paper.PAPER_ROWS],
        completion_bonus=bonus_rows(res), keyframes=keyframes,
    )
    atomic.write_text(paths["json"], json.dumps(summary, indent=1, default=float))
    return paths


# -- figures ------------------------------------------------------------------------------
def _figure(w: float, h: float):
    # Figure + Agg canvas directly: no pyplot global state, no backend switching.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, title: str, fontsize: int, path: Path) -> Path:
    fig.suptitle(title, fontsize=fontsize)
    fig.tight_layout()
    with atomic.atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return path


def plot_keyframes(res: BenchResult, path: Path) -> Path:
    """Grid of the paper episodes' keyframes: one row per episode, one column per stage."""
    eps = res.paper_episodes
    k = len(eps[0].stages)
    fig = _figure(2.2 * k, 2.4 * len(eps))
    for i, e in enumerate(eps):
        for j in range(k):
            ax = fig.add_subplot(len(eps), k, i * k + j + 1)
            ax.imshow(e.frames[j])
            ax.set(xticks=[], yticks=[])
            ax.set_title(f"{e.stages[j] * 100:.0f}% (progress {e.progress[j]:.2f})", fontsize=8)
            if j == 0:
                ax.set_ylabel(f"{e.task}\nseed {e.seed}", fontsize=8)
    return _save(fig, "Completion-sense keyframes (rzjax MJX renders)", 10, path)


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
            ax.plot(s.stages * 100, s.potentials, marker="o", color=colours[s.task],
                    linestyle="-" if seen[s.task] == 1 else "--", label=f"{s.task} (seed {s.seed})")
        ax.set_title(("★ " if m.highlight else "") + m.label, fontsize=8)
        ax.set_xlabel("completion (%)", fontsize=8)
        ax.set_ylabel("Φ(s)", fontsize=8)
        ax.tick_params(labelsize=7)
        if i == 0:
            ax.legend(fontsize=6)
    return _save(fig, f"Potential vs completion — {res.clip_label}", 9, path)


def plot_seeded(res: BenchResult, path: Path) -> Path:
    """Seeded variant: mean ± std of Φ − Φ(0 %) per task, true goal vs distractor goal."""
    ref = res.reference or res.methods[0].key
    tasks = list(res.tasks)
    fig = _figure(3.4 * len(tasks), 3.0)
    for i, t in enumerate(tasks):
        ax = fig.add_subplot(1, len(tasks), i + 1)
        for name, sc, style in (("true goal", res.seeded, "-"),
                                ("distractor", res.seeded_distractor, "--")):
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
    return _save(fig, f"Seeded variant — {res.clip_label}", 9, path)


def write_figures(res: BenchResult, out: Path) -> dict[str, Path]:
    """keyframes.png, potential_vs_completion.png and (seeded runs) seeded_potentials.png."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {"keyframes": plot_keyframes(res, out / "keyframes.png"),
             "potentials": plot_potentials(res, out / "potential_vs_completion.png")}
    if res.seeded:
        paths["seeded"] = plot_seeded(res, out / "seeded_potentials.png")
    return paths
