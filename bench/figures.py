"""The pictures of README.md and docs/notebooks.md, made from the code.

    python bench/figures.py readme       # docs/figures/readme.png
    python bench/figures.py notebooks    # docs/figures/notebook_<name>.png

``readme``: the frames the reward sees along a scripted (oracle) PushCube episode, rendered
by rzjax's in-graph renderer at CLIP's input size with the task's ground-truth progress, beside
a learning curve: evaluation success_once against env steps, read from ``--learning`` (a
bench/learning.py output folder with ``runs/*.json``, a run folder's ``metrics.csv``, or a
``results.csv`` summary, whose steps-to-50/80/90 % and final success of each complete one-seed
row are drawn as milestones).

``notebooks``: runs each notebook the way tests/test_notebooks.py does (a fresh kernel, SMALL
sizes: tiny models and the random-weight CLIP fixture, labelled as such in its plots) and keeps
its main figure, the largest image it shows.
"""

from __future__ import annotations

import argparse
import base64
import csv
import glob
import json
import os
import sys

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIGURES = os.path.join(REPO, "docs", "figures")
DEFAULT_LEARNING = os.path.join(REPO, "docs", "learning", "diagnosis_h200", "results.csv")
# docs/learning/README.md's names for the variants of the diagnosis run
VARIANT_LABELS = {"resets": "fresh initial states every epoch (the default)",
                  "normal": "+ state-independent log-std head",
                  "term": "success ends the episode (ManiSkill)"}
NOTEBOOKS = ("01_quickstart", "02_completion_sense", "03_training",
             "04_reward_in_your_brax_env")


def oracle_frames(task: str, size: int, count: int):
    """``count`` frames (uint8[count, size, size, 3]) of the task's oracle episode from seed 0,
    evenly spaced, with their steps and ground-truth progress."""
    import jax

    from rzjax import tasks
    from rzjax.reward.reward_zero import resolve_render_fn

    env = tasks.make(task)
    orc = tasks.oracle(env)
    render = resolve_render_fn(env, None, None, size, True)

    def episode(key):
        state = env.reset(key)

        def body(carry, _):
            s, o = carry
            action, o = orc.act(o, s)
            s = env.step(s, action)
            return (s, o), s

        _, states = jax.lax.scan(body, (state, orc.init(state)), None,
                                 length=env.episode_length)
        return states

    states = jax.jit(episode)(jax.random.PRNGKey(0))
    steps = np.linspace(0, env.episode_length - 1, count).round().astype(int)
    picked = jax.tree_util.tree_map(lambda x: x[steps], states)
    frames = jax.jit(jax.vmap(render))(picked.pipeline_state)
    progress = jax.jit(jax.vmap(env.progress))(picked)
    return np.asarray(frames), steps + 1, np.asarray(progress), env.goal


def learning_series(path: str) -> tuple[list[tuple[str, np.ndarray, np.ndarray]], str, bool]:
    """[(label, env steps, success_once)], a source note, and whether the points are
    milestones (a results.csv summary) rather than every evaluation."""
    if os.path.isdir(path) and glob.glob(os.path.join(path, "runs", "*.json")):
        series = []
        for p in sorted(glob.glob(os.path.join(path, "runs", "*.json"))):
            with open(p, encoding="utf-8") as f:
                run = json.load(f)
            rows = run["rows"]
            series.append((f"{run['variant']} {run['reward']} seed {run['seed']}",
                           np.array([r["step"] for r in rows]),
                           np.array([r.get("eval/success_once", np.nan) for r in rows])))
        return series, f"{run['card']}, {run.get('date', '')}", False
    if os.path.isdir(path) or path.endswith("metrics.csv"):
        from rzjax.metrics_log import read_csv

        rows = read_csv(os.path.join(path, "metrics.csv") if os.path.isdir(path) else path)
        return [(os.path.basename(os.path.dirname(os.path.abspath(path))),
                 np.array([r["step"] for r in rows]),
                 np.array([r.get("eval/success_once", np.nan) for r in rows]))], path, False
    with open(path, encoding="utf-8") as f:
        table = list(csv.DictReader(f))
    series = []
    for row in table:
        # one seed run to its end: a milestone of a multi-seed mean mixes the seeds
        if row["task"] != "push_cube" or row["complete"] != "True" or row["seeds"] != "1":
            continue
        pts = [(0.0, 0.0)] + [(float(row[f"steps_to_{t}"]), t / 100) for t in (50, 80, 90)
                              if row[f"steps_to_{t}"] not in ("", "nan")]
        pts.append((float(row["steps"]), float(row["success_once"])))
        x, y = (np.array(v) for v in zip(*sorted(pts), strict=True))
        series.append((VARIANT_LABELS.get(row["variant"], row["variant"]), x, y))
    card = table[0]["card"] if table else ""
    return series, f"{card}, bench/learning.py", True


def readme_figure(out: str, learning: str, size: int = 224, count: int = 4) -> str:
    """The README picture: the reward's frames along an episode beside a learning curve."""
    from matplotlib.figure import Figure

    frames, steps, progress, goal = oracle_frames("push_cube", size, count)
    series, source, milestones = learning_series(learning)
    fig = Figure(figsize=(13, 3.4))
    grid = fig.add_gridspec(1, count + 2, width_ratios=[1] * count + [1.4, 1.4])
    for i in range(count):
        ax = fig.add_subplot(grid[0, i])
        ax.imshow(frames[i])
        ax.set_title(f"step {steps[i]}: progress {progress[i]:.2f}", fontsize=8)
        ax.axis("off")
    fig.text(0.01, 0.03, f"What the reward sees ({size}x{size}, rzjax's in-graph renderer): a "
             f"scripted PushCube episode, goal {goal!r}, ground-truth progress", fontsize=8)
    ax = fig.add_subplot(grid[0, count:])
    for label, x, y in series:
        ax.plot(x / 1e6, y, marker="o" if milestones else None, ms=3, label=label)
    ax.set_xlabel("env steps (millions)", fontsize=8)
    ax.set_ylabel("eval success_once", fontsize=8)
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.tick_params(labelsize=7)
    kind = "first evaluation at 50/80/90 %, final" if milestones else "every evaluation"
    ax.set_title(f"PPO on push_cube, dense reward\n({kind}; {source})", fontsize=8)
    ax.legend(fontsize=7, loc="center right")
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    from rzjax.atomic import atomic_path

    os.makedirs(os.path.dirname(out), exist_ok=True)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=100)
    return out


def notebook_figure(name: str, out: str) -> str:
    """Run notebook ``name`` at SMALL size and keep the largest image it shows."""
    import tempfile

    import nbformat
    from nbclient import NotebookClient

    from rzjax.atomic import write_bytes

    nb = nbformat.read(os.path.join(REPO, "notebooks", f"{name}.ipynb"), as_version=4)
    with tempfile.TemporaryDirectory() as work:
        env_small = {**os.environ, "RZJAX_NOTEBOOK_SMALL": "1"}
        os.environ.update(env_small)
        NotebookClient(nb, timeout=3000, kernel_name="python3",
                       resources={"metadata": {"path": work}}).execute()
    images = [base64.b64decode(o["data"]["image/png"]) for c in nb.cells
              if c.cell_type == "code" for o in c.get("outputs", [])
              if "image/png" in o.get("data", {})]
    if not images:
        raise RuntimeError(f"{name} showed no image")
    write_bytes(out, max(images, key=len))
    return out


def main(argv=None) -> int:
    """Make the README picture or the notebooks' figures."""
    from rzjax import xla_cpu

    xla_cpu.configure()
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("what", choices=("readme", "notebooks"))
    p.add_argument("--learning", default=DEFAULT_LEARNING,
                   help="bench/learning.py output folder, run folder or results.csv")
    p.add_argument("--notebooks", nargs="+", default=list(NOTEBOOKS), choices=NOTEBOOKS)
    p.add_argument("--out", default=FIGURES, help="output folder")
    args = p.parse_args(argv)
    if args.what == "readme":
        print(readme_figure(os.path.join(args.out, "readme.png"), args.learning))
    else:
        for name in args.notebooks:
            print(notebook_figure(name, os.path.join(args.out, f"notebook_{name}.png")),
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
