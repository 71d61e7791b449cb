"""Learning benchmark: PPO success vs env steps and vs wall time, tasks x rewards x seeds.

Every run goes through ``rzjax.train.train`` (the product's training path) and is written to
``<out>/runs/<task>__<variant>__<reward>__seed<k>.json`` as soon as it ends, so a run cut
short by a time limit keeps every finished run. The summary (``results.csv``/``.json``,
``table.md`` and ``<task>_curves.png``: success vs env steps and vs training time, mean +- std
over seeds)
is rebuilt from every JSON under ``<out>/runs`` (``--summarize`` alone only rebuilds it).

Training time excludes XLA compilation and evaluation: Brax times each training epoch
(``training/walltime``); the first epoch also compiles, so its time is replaced by the median
of the other epochs. Runs started with ``--shared-gpu`` (several processes on one card) are
marked so: their times are not throughput figures.

    python bench/learning.py --tasks push_cube --rewards dense dense+zero --seeds 0 1 2
    python bench/learning.py --tasks push_cube --variant "term:task.terminate_on_success=true"
    python bench/learning.py --rewards dense+zero --variant "b05:reward.beta=0.5,reward.interval=25"
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import json
import os
import sys
import time

import numpy as np

from rzjax import atomic

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from benchutil import write_results  # noqa: E402
from learning_compare import ORACLE_NOTE, compare_markdown, plot_comparison  # noqa: E402

from rzjax.overrides import parse_variant  # noqa: E402  (one syntax with rzjax.train --set)

THRESHOLDS = (0.5, 0.8, 0.9)
# exclusive: one process on the card; shared: several on one card; cpu: the CPU lane
# (bench/cpu_learning.py, one process per core), seconds of a CPU core, not of a GPU
TIMINGS = ("exclusive", "shared", "cpu")
FIELDS = ["task", "variant", "reward", "reward_model", "seeds", "steps", "complete",
          "success_once",
          "success_once_std", "success_at_end", "success_at_end_std", "return",
          *[f"steps_to_{int(t * 100)}" for t in THRESHOLDS],
          *[f"train_s_to_{int(t * 100)}" for t in THRESHOLDS],
          "reached_50", "reached_80", "reached_90", "train_s", "compile_s", "env_steps_per_s",
          "card", "timing"]


def train_time_curve(rows: list[dict]) -> tuple[np.ndarray, float]:
    """Training seconds (compilation and evaluation excluded) at each row; compile estimate."""
    wall = np.asarray([r.get("training/walltime", np.nan) for r in rows], float)
    steps = np.asarray([r["step"] for r in rows], float)
    if len(rows) < 2 or not np.isfinite(wall[1:]).any():
        return np.full(len(rows), np.nan), float("nan")
    epoch = np.diff(np.concatenate([[0.0], np.where(np.isfinite(wall), wall, 0.0)[1:]]))
    steady = float(np.median(epoch[1:])) if len(epoch) > 1 else float(epoch[0])
    compile_s = max(float(epoch[0]) - steady, 0.0)
    epoch[0] = min(epoch[0], steady)
    out = np.concatenate([[0.0], np.cumsum(epoch)])
    return np.where(steps > 0, out, 0.0), compile_s


def first_reaching(x: np.ndarray, y: np.ndarray, threshold: float) -> float:
    """The first x where y >= threshold (nan if never)."""
    hit = np.nonzero(y >= threshold)[0]
    return float(x[hit[0]]) if len(hit) else float("nan")


def run_one(task: str, variant: tuple[str, dict, dict], reward: str, seed: int,
            args: argparse.Namespace, path: str) -> dict:
    """Train one (task, variant, reward, seed), rewriting its JSON at ``path`` after every
    evaluation (``complete`` False until the run ends); return the record."""
    import jax

    from rzjax.experiment import Callback, experiment
    from rzjax.reward.config import RewardZeroConfig
    from rzjax.train import train

    name, task_over, ppo_over, reward_over = variant
    if args.steps:
        ppo_over = {"num_timesteps": args.steps, **ppo_over}
    ppo_over = {"num_eval_envs": args.eval_envs, **ppo_over}
    rz = RewardZeroConfig(**{"potential": args.potential, "interval": args.interval,
                             **reward_over})
    config = experiment(task, reward, seed=seed, reward_config=rz, clip=args.clip,
                        task_overrides=task_over, final_eval_envs=args.final_eval_envs,
                        train_metrics=args.train_metrics, **ppo_over)
    record = {"task": task, "variant": name, "reward": reward, "seed": seed,
              "reward_model": None, "random_weights": False, "task_overrides": task_over,
              "reward_overrides": reward_over,
              "ppo": dataclasses.asdict(config.ppo), "rows": [], "final": None,
              "complete": False, "card": jax.devices()[0].device_kind,
              "timing": args.timing or ("shared" if args.shared_gpu else "exclusive"),
              "date": time.strftime("%Y-%m-%d")}
    t0 = time.time()

    def save():
        train_s, compile_s = train_time_curve(record["rows"])
        record["compile_s"], record["wall_s"] = compile_s, time.time() - t0
        for row, t in zip(record["rows"], train_s, strict=True):
            row["train_s"] = float(t)
        atomic.write_text(path, json.dumps(record, default=float))

    class Writer(Callback):
        def on_start(self, run):
            record["reward_model"] = run.reward_model
            record["random_weights"] = run.random_weights

        def on_eval(self, row):
            record["rows"].append(dict(row))
            save()

    clip_model = None
    if args.random_clip_weights and reward != "dense" and rz.potential != "oracle":
        from ppo_sps import random_weight_clip

        clip_model = random_weight_clip(args.clip)  # RunInfo.random_weights says so
    result = train(config, [Writer()], clip_model=clip_model)
    record["final"], record["complete"] = result.final_eval, True
    save()
    return record


def final_stats(run: dict) -> dict:
    """The final evaluation of a run, or its last evaluation row if it was cut short."""
    if run.get("complete") and run["final"]:
        return run["final"]
    last = run["rows"][-1] if run["rows"] else {}
    return {k: last.get(f"eval/{k}", float("nan"))
            for k in ("success_once", "success_at_end", "return")}


def summarize_group(runs: list[dict]) -> dict:
    """One table row from the seeds of one (task, variant, reward)."""
    r0 = runs[0]
    fin = {k: np.asarray([final_stats(r)[k] for r in runs]) for k in
           ("success_once", "success_at_end", "return")}
    row = {"task": r0["task"], "variant": r0["variant"], "reward": r0["reward"],
           "reward_model": r0["reward_model"], "seeds": len(runs),
           # records written before the field existed scored with real weights or none
           "random_weights": any(r.get("random_weights", False) for r in runs),
           "steps": int(max(r["rows"][-1]["step"] for r in runs)),
           "success_once": fin["success_once"].mean(),
           "success_once_std": fin["success_once"].std(),
           "success_at_end": fin["success_at_end"].mean(),
           "success_at_end_std": fin["success_at_end"].std(), "return": fin["return"].mean(),
           "card": r0["card"], "timing": r0["timing"],
           "complete": all(r.get("complete") for r in runs)}
    for t in THRESHOLDS:
        s = [first_reaching(np.asarray([x["step"] for x in r["rows"]]),
                            np.asarray([x.get("eval/success_once", np.nan) for x in r["rows"]]),
                            t) for r in runs]
        w = [first_reaching(np.asarray([x["train_s"] for x in r["rows"]]),
                            np.asarray([x.get("eval/success_once", np.nan) for x in r["rows"]]),
                            t) for r in runs]
        # mean over the seeds that got there; reached_<t> says how many did
        row[f"steps_to_{int(t * 100)}"] = float(np.nanmean(s)) if np.isfinite(s).any() else np.nan
        row[f"train_s_to_{int(t * 100)}"] = float(np.nanmean(w)) if np.isfinite(w).any() \
            else np.nan
        row[f"reached_{int(t * 100)}"] = f"{int(np.isfinite(s).sum())}/{len(runs)}"
    row["train_s"] = float(np.mean([r["rows"][-1]["train_s"] for r in runs]))
    row["compile_s"] = float(np.mean([r["compile_s"] for r in runs]))
    sps = [r["rows"][-1].get("training/sps", np.nan) for r in runs]
    row["env_steps_per_s"] = float(np.nanmean(sps)) if np.isfinite(sps).any() else np.nan
    return row


def _fmt(v, digits=0) -> str:
    if isinstance(v, float) and not np.isfinite(v):
        return "–"
    if isinstance(v, float):
        return f"{v:,.{digits}f}"
    return str(v)


def markdown(rows: list[dict]) -> str:
    """The summary as a markdown table."""
    head = ("| task | variant | reward | seeds | env steps | success_once | success_at_end | "
            "steps to 50 % / 80 % / 90 % | train s to 50 % / 80 % / 90 % | card |")
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        steps = " / ".join(_fmt(r[f"steps_to_{int(t * 100)}"] / 1e6, 2) + ("M" if np.isfinite(
            r[f"steps_to_{int(t * 100)}"]) else "") for t in THRESHOLDS)
        secs = " / ".join(_fmt(r[f"train_s_to_{int(t * 100)}"], 1) for t in THRESHOLDS)
        timing = {"exclusive": "", "cpu": " (CPU times: one core per run)"}.get(
            r["timing"], " (shared card: times not comparable)")
        if not r["complete"]:
            timing += " (cut short: last evaluation)"
        reward = r["reward"]
        if r.get("random_weights"):
            reward += " (RANDOM-weight CLIP: wall time only, success means nothing)"
        lines.append(
            f"| {r['task']} | {r['variant']} | {reward} | {r['seeds']} | "
            f"{r['steps'] / 1e6:.1f}M | {r['success_once']:.3f} ± {r['success_once_std']:.3f} | "
            f"{r['success_at_end']:.3f} ± {r['success_at_end_std']:.3f} | {steps} | {secs} | "
            f"{r['card']}{timing} |")
    return "\n".join(lines) + "\n"


def plot_task(task: str, groups: dict[str, list[dict]], path: str) -> str:
    """success_once vs env steps and vs training time, mean +- std band per group."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4))
    axes = fig.subplots(1, 2)
    for label, runs in groups.items():
        for ax, xkey in zip(axes, ("step", "train_s"), strict=True):
            # runs cut short are shorter: pad with NaN, average what each evaluation has
            n = max(len(r["rows"]) for r in runs)
            pad = [[np.nan] * (n - len(r["rows"])) for r in runs]
            x = np.nanmean([[row[xkey] for row in r["rows"]] + p for r, p in
                            zip(runs, pad, strict=True)], axis=0)
            y = np.asarray([[row.get("eval/success_once", np.nan) for row in r["rows"]] + p
                            for r, p in zip(runs, pad, strict=True)])
            m, s = np.nanmean(y, 0), np.nanstd(y, 0)
            line, = ax.plot(x, m, label=f"{label} ({len(runs)} seeds)")
            ax.fill_between(x, m - s, m + s, color=line.get_color(), alpha=0.2)
    axes[0].set_xlabel("env steps")
    axes[1].set_xlabel("training time, s (compilation and evaluation excluded)")
    for ax in axes:
        ax.set_ylabel("eval success_once")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    card = next(iter(groups.values()))[0]["card"]
    fig.suptitle(f"{task}: PPO success (mean ± std over seeds; {card})")
    with atomic.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    return path


def summarize(out: str) -> list[dict]:
    """Rebuild summary.csv, table.md and the curve plots from every run JSON under out."""
    runs = []
    for p in sorted(glob.glob(os.path.join(out, "runs", "*.json"))):
        with open(p) as f:
            run = json.load(f)
        if run["rows"]:
            runs.append(run)
    groups: dict[tuple, list[dict]] = {}
    for r in runs:
        groups.setdefault((r["task"], r["variant"], r["reward"]), []).append(r)
    rows = [summarize_group(g) for g in groups.values()]
    write_results(out, FIELDS, rows, {"thresholds": THRESHOLDS})
    table = markdown(rows)
    if any(str(r.get("reward_model", "")).startswith("oracle") for r in rows):
        table += "\n" + ORACLE_NOTE + "\n"
    atomic.write_text(os.path.join(out, "table.md"), table)
    for task in sorted({k[0] for k in groups}):
        plot_task(task, {f"{v} {rw}": g for (t, v, rw), g in groups.items() if t == task},
                  os.path.join(out, f"{task}_curves.png"))
    comparison = compare_markdown(groups)
    if comparison:
        atomic.write_text(os.path.join(out, "reward_zero.md"), comparison)
        for (task, variant, reward), dense in groups.items():
            zero = groups.get((task, variant, "dense+zero"))
            if reward == "dense" and zero:
                suffix = "" if variant == "default" else f"_{variant}"
                plot_comparison(task, variant, dense, zero,
                                os.path.join(out, f"reward_zero_{task}{suffix}.png"))
    print(markdown(rows) + comparison)
    return rows


def build_parser() -> argparse.ArgumentParser:
    """The command line (the CPU lane parses its plan lines with it too)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", nargs="+", default=["push_cube"])
    p.add_argument("--rewards", nargs="+", default=["dense"],
                   choices=["dense", "dense+zero", "zero"])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--variant", action="append", default=[],
                   help='NAME:task.FIELD=V,ppo.FIELD=V (repeatable; default "default:")')
    p.add_argument("--steps", type=int, default=None, help="env steps (default: the task's)")
    p.add_argument("--eval-envs", type=int, default=256, help="eval episodes per evaluation")
    p.add_argument("--final-eval-envs", type=int, default=512)
    p.add_argument("--potential", default="oracle", choices=["oracle", "clip_direct"])
    p.add_argument("--interval", type=int, default=1, help="Reward-Zero interval")
    p.add_argument("--clip", default="ViT-B-32")
    p.add_argument("--random-clip-weights", action="store_true",
                   help="the --clip architecture with RANDOM weights (wall-time cost only: its "
                        "success means nothing; the run's reward_model says RANDOM WEIGHTS)")
    p.add_argument("--order", default="seed", choices=["seed", "reward"],
                   help="run order: seed-major or reward-major")
    p.add_argument("--shared-gpu", action="store_true",
                   help="mark the runs' timings as measured on a shared card")
    p.add_argument("--timing", default=None, choices=list(TIMINGS),
                   help="label of the runs' timings (default: exclusive, or shared with "
                        "--shared-gpu; the CPU lane passes cpu)")
    p.add_argument("--train-metrics", action="store_true",
                   help="log the training episodes' metrics into the rows (Phi and sigma "
                        "statistics among them; one host callback per PPO update)")
    p.add_argument("--out", default="results/learning")
    p.add_argument("--summarize", action="store_true", help="only rebuild the summary")
    p.add_argument("--no-summary", action="store_true",
                   help="train only; leave the summary to a later --summarize")
    return p


def run_name(task: str, variant: str, reward: str, seed: int) -> str:
    """The file stem of one run under ``<out>/runs``."""
    return f"{task}__{variant}__{reward.replace('+', '_')}__seed{seed}"


def planned_runs(args: argparse.Namespace) -> list[tuple[str, str, str, str, int]]:
    """(name, task, variant text, reward, seed) of every run ``args`` asks for, in run order."""
    texts = args.variant or ["default:"]
    # seed-major (default): a cut-short call keeps balanced groups; reward-major finishes
    # every seed of the first reward first
    order = ([(s, r) for s in args.seeds for r in args.rewards] if args.order == "seed"
             else [(s, r) for r in args.rewards for s in args.seeds])
    return [(run_name(task, parse_variant(text)[0], reward, seed), task, text, reward, seed)
            for task in args.tasks for text in texts for seed, reward in order]


def main(argv: list[str] | None = None) -> int:
    """CLI entry point."""
    p = build_parser()
    args = p.parse_args(argv)
    try:
        runs = planned_runs(args)
    except ValueError as e:
        p.error(str(e))
    if not args.summarize:
        os.makedirs(os.path.join(args.out, "runs"), exist_ok=True)
        for name, task, text, reward, seed in runs:
            path = os.path.join(args.out, "runs", name + ".json")
            rec = run_one(task, parse_variant(text), reward, seed, args, path)
            fe = rec["final"]
            print(f"{name}: success_once {fe['success_once']:.3f} success_at_end "
                  f"{fe['success_at_end']:.3f} train {rec['rows'][-1]['train_s']:.1f}"
                  f" s, compile {rec['compile_s']:.0f} s", flush=True)
    if not args.no_summary:
        summarize(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
