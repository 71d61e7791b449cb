"""The learning benchmark's CPU lane: run plan files on a CPU, one job per core, resumable.

A plan line is ``NAME ARGS...`` with ``bench/learning.py`` arguments (the format of
``bench/gpu_learning.sh``; ``#`` starts a comment). Every line is expanded into single runs
(one task, variant, reward and seed each; a run named by two lines runs once) and the runs go
to ``--jobs`` worker processes (default: the core count), each ``bench/learning.py`` with one
XLA:CPU thread and the ``rzjax.xla_cpu`` settings, so N jobs fill N cores. Each run writes its
JSON under ``<out>/runs`` after every evaluation and marks it complete at the end; the lane
rebuilds the summary (``results.csv``, ``table.md``, ``reward_zero.md``, curves) after each
finished run.

Started again, the lane skips every run whose JSON is complete and redoes (from the start) a run
that was cut off, so a plan spreads over several sittings without losing a finished run. The
plan files are read again after each finished run: lines added (or reordered) while the lane
runs are picked up there. It
prints what it will run, what it skips, and an estimate of the time left (from the env-steps/s
of the runs already in ``<out>``, else ``--sps``). Rows are labelled ``card=cpu`` and
``timing=cpu``: their seconds are seconds of one CPU core, not GPU throughput; their
steps-to-success compare with any machine's.

    python bench/cpu_learning.py bench/plans/cpu_push_cube.txt --out docs/learning/2026-12-21_cpu
    python bench/cpu_learning.py PLAN... --out DIR --dry-run     # what would run, nothing else
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shlex
import signal
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import learning  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
# One XLA:CPU worker per job: N jobs then fill N cores instead of fighting for them.
JOB_ENV = {"PJRT_NPROC": "1", "PYTHONUNBUFFERED": "1"}
# Measured on a 2-core machine (push_cube, 4096 envs, one core per run): the estimate used
# until a run of the out folder gives a better one.
DEFAULT_SPS = 650.0
DEFAULT_OVERHEAD_S = 300.0  # compilation + evaluations of one run


@dataclasses.dataclass(frozen=True)
class Run:
    """One (task, variant, reward, seed) of a plan, with the learning.py argv that trains it."""

    name: str
    plan_line: str
    argv: tuple[str, ...]
    steps: int | None


def parse_plan(path: str) -> list[tuple[str, list[str]]]:
    """(line name, learning.py args) of every non-comment line of a plan file."""
    lines = []
    with open(path) as f:
        for number, raw in enumerate(f, 1):
            text = raw.split("#", 1)[0].strip()
            if not text:
                continue
            name, *args = shlex.split(text)
            if not args:
                raise ValueError(f"{path}:{number}: plan line {name!r} has no arguments")
            lines.append((name, args))
    return lines


def expand(plan_lines: list[tuple[str, list[str]]]) -> list[Run]:
    """Single runs of the plan lines, in plan order, each once."""
    parser = learning.build_parser()
    runs: dict[str, Run] = {}
    for line_name, args in plan_lines:
        try:
            ns = parser.parse_args(args)
        except SystemExit:
            raise ValueError(f"plan line {line_name!r}: bad learning.py arguments: "
                             f"{' '.join(args)}") from None
        for key in ("out", "summarize", "no_summary", "timing", "shared_gpu"):
            if getattr(ns, key) != parser.get_default(key):
                flag = "--" + key.replace("_", "-")
                raise ValueError(f"plan line {line_name!r}: the lane sets {flag}")
        base = _strip(args, ("--tasks", "--rewards", "--seeds", "--variant", "--order"))
        for name, task, text, reward, seed in learning.planned_runs(ns):
            argv = (*base, "--tasks", task, "--rewards", reward, "--seeds", str(seed),
                    "--variant", text)
            runs.setdefault(name, Run(name, line_name, argv, ns.steps))
    return list(runs.values())


def _strip(args: list[str], flags: tuple[str, ...]) -> list[str]:
    """``args`` without the given flags and their values (``--flag v...`` or ``--flag=v``)."""
    out, skipping = [], False
    for a in args:
        if a.startswith("--"):
            skipping = a.split("=", 1)[0] in flags
            if skipping:
                continue
        if not skipping:
            out.append(a)
    return out


def run_state(out: str, name: str) -> str:
    """"done" (complete JSON), "cut" (a JSON that never completed, or unreadable) or "todo"."""
    path = os.path.join(out, "runs", name + ".json")
    if not os.path.exists(path):
        return "todo"
    try:
        with open(path) as f:
            return "done" if json.load(f).get("complete") else "cut"
    except (OSError, ValueError):
        return "cut"


def measured_rate(out: str) -> tuple[float, float] | None:
    """(requested env steps per wall second, 0 overhead) of the complete runs in ``out``.

    Requested steps, since Brax trains more than it is asked for and the plan knows only the
    request; wall seconds include compilation and evaluations.
    """
    folder = os.path.join(out, "runs")
    steps = wall = 0.0
    for p in sorted(os.listdir(folder)) if os.path.isdir(folder) else []:
        try:
            with open(os.path.join(folder, p)) as f:
                r = json.load(f)
        except (OSError, ValueError):
            continue
        if r.get("complete") and r.get("timing") == "cpu" and r.get("wall_s"):
            steps += r["ppo"]["num_timesteps"]
            wall += r["wall_s"]
    return (steps / wall, 0.0) if wall > 0 else None


def estimate_s(runs: list[Run], jobs: int, sps: float, overhead_s: float,
               default_steps: int) -> float:
    """Wall seconds for ``runs`` spread over ``jobs`` processes (longest-first packing)."""
    costs = sorted(((r.steps or default_steps) / sps + overhead_s for r in runs), reverse=True)
    lanes = [0.0] * max(jobs, 1)
    for c in costs:
        lanes[lanes.index(min(lanes))] += c
    return max(lanes) if runs else 0.0


def _hms(seconds: float) -> str:
    m = int(seconds // 60)
    return f"{m // 60} h {m % 60:02d} min" if m >= 60 else f"{m} min"


def job_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of one job: one XLA:CPU thread plus the rzjax.xla_cpu flags."""
    from rzjax import xla_cpu

    env = dict(os.environ if base is None else base)
    env.update(JOB_ENV)
    xla_cpu.configure(env)
    return env


def launch(run: Run, out: str, python: str) -> subprocess.Popen:
    """Start ``run`` as a learning.py process logging to ``<out>/logs/<name>.log``."""
    os.makedirs(os.path.join(out, "logs"), exist_ok=True)
    log = open(os.path.join(out, "logs", run.name + ".log"), "w")  # noqa: SIM115 (child owns it)
    cmd = [python, os.path.join(HERE, "learning.py"), *run.argv, "--out", out,
           "--timing", "cpu", "--no-summary"]
    log.write("$ " + shlex.join(cmd) + "\n")
    log.flush()
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=job_env())


def schedule(runs: list[Run], out: str, jobs: int, python: str,
             on_finish=None, refresh=None) -> dict[str, int]:
    """Run ``runs``, ``jobs`` at a time; return each run's exit code.

    ``refresh()``, called after each finished run, gives the plan's runs again (plan files
    edited while the lane runs take effect then); runs that are complete, running or already
    tried in this call are left out.
    """
    pending, active, codes = list(runs), {}, {}
    try:
        while pending or active:
            while pending and len(active) < jobs:
                run = pending.pop(0)
                active[run.name] = (run, launch(run, out, python), time.time())
                print(f"[lane] start {run.name}", flush=True)
            time.sleep(1.0)
            for name, (run, proc, t0) in list(active.items()):
                if proc.poll() is None:
                    continue
                del active[name]
                codes[name] = proc.returncode
                state = run_state(out, name)
                ok = proc.returncode == 0 and state == "done"
                print(f"[lane] {'done' if ok else 'FAILED'} {name} in {_hms(time.time() - t0)}"
                      + ("" if ok else f" (exit {proc.returncode}, see logs/{name}.log)"),
                      flush=True)
                if refresh:
                    pending = [r for r in refresh() if r.name not in active
                               and r.name not in codes and run_state(out, r.name) != "done"]
                if on_finish:
                    on_finish(run, ok, pending, active)
    finally:
        for _, proc, _ in active.values():
            proc.send_signal(signal.SIGTERM)
        for _, proc, _ in active.values():
            proc.wait()
    return codes


def main(argv: list[str] | None = None) -> int:
    """CLI entry point."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("plans", nargs="+", help="plan files, run in the order given")
    p.add_argument("--out", required=True, help="result folder (runs/, logs/, the summary)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="runs at a time (default: the core count)")
    p.add_argument("--sps", type=float, default=DEFAULT_SPS,
                   help="env steps/s of one job, for the estimate until a run in --out gives one")
    p.add_argument("--default-steps", type=int, default=2_000_000,
                   help="env steps assumed for a run without --steps (the estimate only)")
    p.add_argument("--dry-run", action="store_true", help="print the plan and the estimate only")
    args = p.parse_args(argv)
    if args.jobs < 1:
        p.error(f"--jobs={args.jobs}: must be >= 1")
    try:
        runs = expand([line for plan in args.plans for line in parse_plan(plan)])
    except (OSError, ValueError) as e:
        p.error(str(e))
    states = {r.name: run_state(args.out, r.name) for r in runs}
    todo = [r for r in runs if states[r.name] != "done"]
    for r in runs:
        label = {"done": "skip (complete)", "cut": "redo (cut off)", "todo": "run"}[states[r.name]]
        print(f"[lane] {label:16s} {r.name}  [{r.plan_line}]")
    rate = measured_rate(args.out)
    sps, overhead = rate if rate else (args.sps, DEFAULT_OVERHEAD_S)
    source = "measured in --out" if rate else "--sps"
    print(f"[lane] {len(runs) - len(todo)} complete, {len(todo)} to run on {args.jobs} jobs: "
          f"about {_hms(estimate_s(todo, args.jobs, sps, overhead, args.default_steps))} "
          f"({sps:,.0f} env-steps/s per job, {source})", flush=True)
    if args.dry_run or not todo:
        if not args.dry_run and runs:
            learning.summarize(args.out)
        return 0
    os.makedirs(os.path.join(args.out, "runs"), exist_ok=True)

    def on_finish(run, ok, pending, active):
        if ok:
            learning.summarize(args.out)
        left = pending + [r for r, _, _ in active.values()]
        print(f"[lane] {len(left)} left: about "
              f"{_hms(estimate_s(left, args.jobs, sps, overhead, args.default_steps))}",
              flush=True)

    def refresh():
        try:
            return expand([line for plan in args.plans for line in parse_plan(plan)])
        except (OSError, ValueError) as e:
            print(f"[lane] plan not re-read ({e}); keeping the runs it had", flush=True)
            return runs

    codes = schedule(todo, args.out, args.jobs, sys.executable, on_finish, refresh)
    failed = [n for n, c in codes.items() if c != 0 or run_state(args.out, n) != "done"]
    if failed:
        print(f"[lane] {len(failed)} run(s) failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
