"""Dense vs dense + Reward-Zero from learning-benchmark runs: per-seed numbers, mean ± std, ratio.

Used by ``bench/learning.py``'s summary: ``reward_zero.md`` (one table per task and variant that
has both arms) and ``reward_zero_<task>.png`` (both arms' success vs env steps, mean ± std band).

Steps to a success level are censored: a seed that never reaches the level within its budget
counts as its last trained step and the cell says ``≥`` and how many seeds got there, so a seed
that fails makes its arm look slower, never faster. "Beyond seed spread" is ``yes`` when the gap
between the two means is larger than the two standard deviations added (the ±1 std intervals do
not overlap); with three seeds this is a rough screen, not a significance test.
"""

from __future__ import annotations

import numpy as np

THRESHOLDS = (0.5, 0.8, 0.9)
ORACLE_NOTE = (
    "The oracle potential is the task's ground-truth progress in [0, 1] standing in for CLIP "
    "(no rendering, no CLIP): these rows measure Reward-Zero's shaping mechanism "
    "(σ(k(Φ−τ)), ΔΦ, β, interval) on a perfect progress signal, not CLIP's judgement.")


def steps_to(run: dict, threshold: float, key: str = "step") -> tuple[float, bool]:
    """(``key`` of the first evaluation with success_once ≥ threshold, reached); the last if never.

    ``key`` is "step" (env steps) or "train_s" (training seconds).
    """
    for row in run["rows"]:
        if row.get("eval/success_once", float("nan")) >= threshold:
            return float(row[key]), True
    return float(run["rows"][-1][key]), False


def final(run: dict, key: str) -> float:
    """The final evaluation's ``key`` (the last evaluation row's for a cut-short run)."""
    if run.get("complete") and run.get("final"):
        return float(run["final"][key])
    return float(run["rows"][-1].get(f"eval/{key}", float("nan")))


def arm_stats(runs: list[dict]) -> dict:
    """Per-metric (values per seed, reached flags) of one arm's seeds."""
    out = {}
    for t in THRESHOLDS:
        for key in ("step", "train_s"):
            vals, hit = zip(*(steps_to(r, t, key) for r in runs), strict=True)
            name = "steps" if key == "step" else "train_s"
            out[f"{name}_to_{int(t * 100)}"] = (np.asarray(vals), np.asarray(hit))
    for key in ("success_once", "success_at_end"):
        vals = np.asarray([final(r, key) for r in runs])
        out[key] = (vals, np.ones(len(runs), bool))
    return out


def beyond_spread(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the means differ by more than the two standard deviations added."""
    return bool(abs(a.mean() - b.mean()) > a.std() + b.std())


def _num(v: float, kind: str) -> str:
    return {"steps": f"{v / 1e6:.2f}M", "s": f"{v:,.0f} s", "rate": f"{v:.3f}"}[kind]


def _cell(vals: np.ndarray, hit: np.ndarray, kind: str) -> str:
    text = f"{_num(vals.mean(), kind)} ± {_num(vals.std(), kind)}"
    if kind == "rate":
        return text
    return (text if hit.all() else "≥ " + text) + f" ({int(hit.sum())}/{len(hit)})"


def _per_seed(vals: np.ndarray, hit: np.ndarray, kind: str) -> str:
    return ", ".join(_num(v, kind) if h else f"–(≥{_num(v, kind)})"
                     for v, h in zip(vals, hit, strict=True))


def compare_table(dense: list[dict], zero: list[dict]) -> str:
    """The markdown table of one (task, variant): both arms, their ratio, the spread verdict."""
    d, z = arm_stats(dense), arm_stats(zero)
    seeds = lambda runs: ", ".join(str(r["seed"]) for r in sorted(runs, key=lambda r: r["seed"]))
    lines = [f"seeds: dense {seeds(dense)}; dense + Reward-Zero {seeds(zero)}", "",
             "| metric | dense (mean ± std) | dense + Reward-Zero (mean ± std) "
             "| ratio (RZ / dense) | beyond seed spread | dense per seed | RZ per seed |",
             "|" + "---|" * 7]
    timing = {"cpu": "CPU s", "exclusive": "s"}.get(zero[0].get("timing"), "s, shared card")
    rows = [(f"env steps to {int(t * 100)} % success_once", f"steps_to_{int(t * 100)}", "steps")
            for t in THRESHOLDS]
    rows += [("final success_once", "success_once", "rate"),
             ("final success_at_end", "success_at_end", "rate")]
    rows += [(f"training {timing} to {int(t * 100)} %", f"train_s_to_{int(t * 100)}", "s")
             for t in THRESHOLDS]
    for label, key, kind in rows:
        (dv, dh), (zv, zh) = d[key], z[key]
        ratio = zv.mean() / dv.mean() if dv.mean() > 0 else float("nan")
        ratio_text = f"{ratio:.2f}" if np.isfinite(ratio) else "–"
        if kind != "rate" and not (dh.all() and zh.all()):
            ratio_text += " (censored)"
        lines.append(f"| {label} | {_cell(dv, dh, kind)} | {_cell(zv, zh, kind)} | {ratio_text} "
                     f"| {'yes' if beyond_spread(dv, zv) else 'no'} | {_per_seed(dv, dh, kind)} "
                     f"| {_per_seed(zv, zh, kind)} |")
    return "\n".join(lines) + "\n"


def compare_markdown(groups: dict[tuple, list[dict]]) -> str:
    """``reward_zero.md``: one section per (task, variant) holding both rewards, else ''."""
    parts = []
    for (task, variant, reward), dense in sorted(groups.items()):
        zero = groups.get((task, variant, "dense+zero"))
        if reward != "dense" or not zero:
            continue
        r0 = zero[0]
        budget = max(r["rows"][-1]["step"] for r in dense + zero)
        parts.append(f"## {task}, variant `{variant}`\n\nReward model: {r0.get('reward_model')}; "
                     f"card: {r0.get('card')}; env steps trained: {budget / 1e6:.2f}M; date "
                     f"{r0.get('date', '?')}.\n\n" + compare_table(dense, zero))
    if not parts:
        return ""
    head = ("# Dense vs dense + Reward-Zero\n\nSuccess is ManiSkill's `success_once` on the "
            "unshaped evaluation env. Steps to a level are censored at the budget (`≥`, seeds "
            "that got there in brackets); *beyond seed spread* means the two means differ by "
            "more than the two standard deviations added (three seeds: a screen, not a test).\n")
    oracle = any(g[0].get("reward_model", "").startswith("oracle") for g in groups.values())
    return head + ("\n" + ORACLE_NOTE + "\n" if oracle else "") + "\n" + "\n".join(parts)


def plot_comparison(task: str, variant: str, dense: list[dict], zero: list[dict],
                    path: str) -> str:
    """Both arms' success_once vs env steps (mean ± std band over seeds) to ``path``."""
    from matplotlib.figure import Figure

    from rzjax import atomic

    fig = Figure(figsize=(6.5, 4))
    ax = fig.subplots()
    for label, runs in (("dense", dense), ("dense + Reward-Zero", zero)):
        n = min(len(r["rows"]) for r in runs)
        x = np.mean([[row["step"] for row in r["rows"][:n]] for r in runs], axis=0)
        y = np.asarray([[row.get("eval/success_once", np.nan) for row in r["rows"][:n]]
                        for r in runs])
        m, s = y.mean(0), y.std(0)
        line, = ax.plot(x / 1e6, m, label=f"{label} ({len(runs)} seeds; thin: each seed)")
        # Success is a rate: the band stops at 0 and 1, and the seeds show what the std hides.
        ax.fill_between(x / 1e6, np.clip(m - s, 0, 1), np.clip(m + s, 0, 1),
                        color=line.get_color(), alpha=0.2)
        for seed_y in y:
            ax.plot(x / 1e6, seed_y, color=line.get_color(), lw=0.7, alpha=0.45)
    ax.set_xlabel("env steps (M)")
    ax.set_ylabel("eval success_once")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    model = zero[0].get("reward_model", "")
    potential = "oracle potential" if str(model).startswith("oracle") else model
    fig.suptitle(f"{task} ({variant}): dense vs dense + Reward-Zero ({potential})\n"
                 f"success_once, mean ± std over seeds; {zero[0].get('card')}", fontsize=9)
    with atomic.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    return path
