"""Success rate of every task's scripted oracle over random seeds, in MJX (vmapped).

One compiled ``lax.scan`` runs a whole episode for all seeds at once; the same compiled
function also runs the named baseline, a uniform-random policy on the same seeds (the action
source is picked by a traced flag, so both share one compilation). A task passes when its
oracle succeeds (ManiSkill's success at any step of the episode) on >= 90% of the seeds.

    python bench/oracle_success.py                      # all tasks, 100 seeds
    python bench/oracle_success.py --tasks push_cube --num-seeds 20
    python bench/oracle_success.py --quick              # CPU smoke test (8 seeds)
    python bench/oracle_success.py --impl jax,warp      # both physics backends, same seeds

With several ``--impl`` backends each task gets one row per backend (the first is the
reference): ``seeds_differ`` lists the seeds whose oracle success differs from the reference
row's, so "equal within noise" can be checked seed by seed.

Writes results/oracle_success/{results.csv,results.json} and prints a table.
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback

import numpy as np
from benchutil import add_impl_flag, parse_overrides, write_results  # noqa: E402  (bench/ on path)

REQUIRED = 0.9
FIELDS = ["task", "impl", "seeds", "oracle_success", "random_success", "mean_first_success_step",
          "max_first_success_step", "success_at_end", "episode_length", "nan_episodes",
          "compile_s", "run_s", "seeds_differ", "passed", "device", "note"]


def _parse():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="8 seeds (CPU smoke test)")
    ap.add_argument("--tasks", nargs="+", default=[],
                    help="task names, space- or comma-separated (default: all registered tasks)")
    ap.add_argument("--num-seeds", type=int, default=100, help="episodes per task")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--set", default="", metavar="K=V,...",
                    help="task config overrides for every task, e.g. ls_iterations=4")
    add_impl_flag(ap, "; the first is the reference of seeds_differ")
    ap.add_argument("--out", default="results/oracle_success")
    return ap.parse_args()


def evaluate(env, seeds) -> dict:
    """Oracle and random-policy success of ``env`` on integer ``seeds`` (one compilation)."""
    import jax
    import jax.numpy as jnp

    from rzjax.tasks.base import oracle

    orc = oracle(env)

    def episode(key, use_oracle):
        state = env.reset(key)
        ostate = orc.init(state)

        def body(carry, k):
            s, o = carry
            a_orc, o = orc.act(o, s)
            a_rnd = jax.random.uniform(k, (env.action_size,), minval=-1.0, maxval=1.0)
            s = env.step(s, jnp.where(use_oracle, a_orc, a_rnd))
            return (s, o), (s.metrics["success"], s.metrics["nan"])

        ks = jax.random.split(jax.random.fold_in(key, 7), env.episode_length)
        _, (succ, nan) = jax.lax.scan(body, (state, ostate), ks)
        return succ, nan

    keys = jnp.stack([jax.random.PRNGKey(int(s)) for s in seeds])
    run = jax.jit(jax.vmap(episode, in_axes=(0, None)))
    t = time.perf_counter()
    compiled = run.lower(keys, jnp.asarray(True)).compile()
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    succ, nan = jax.block_until_ready(compiled(keys, jnp.asarray(True)))
    run_s = time.perf_counter() - t
    rsucc, _ = compiled(keys, jnp.asarray(False))
    return {**summarise(succ, nan, rsucc, seeds),
            "compile_s": compile_s, "run_s": run_s}


def summarise(succ, nan, rsucc, seeds) -> dict:
    """Per-seed [S, T] success / nan flags (oracle) and random-policy success -> row fields.

    Steps are indices into the episode's scan (0 = the state after the first action), as in
    every earlier report. ``success_at_end``: fraction of seeds still successful at the last
    step (an oracle should hold its success)."""
    succ, nan, rsucc = (np.asarray(a) > 0 for a in (succ, nan, rsucc))
    if succ.ndim != 2 or succ.shape != nan.shape or succ.shape[0] != len(seeds):
        raise ValueError(f"expected [seeds, steps] flags for {len(seeds)} seeds; got success "
                         f"{succ.shape}, nan {nan.shape}")
    once = succ.any(axis=1)
    first = np.argmax(succ, axis=1)
    return {
        "oracle_success": float(once.mean()),
        "random_success": float(rsucc.any(axis=1).mean()),
        "mean_first_success_step": float(first[once].mean()) if once.any() else float("nan"),
        "max_first_success_step": int(first[once].max()) if once.any() else -1,
        "success_at_end": float(succ[:, -1].mean()),
        "nan_episodes": int(nan.any(axis=1).sum()),
        "failed_seeds": [int(s) for s, ok in zip(seeds, once, strict=True) if not ok],
    }


def seeds_differ(row: dict, reference: dict) -> list[int]:
    """Seeds where ``row``'s oracle succeeded and ``reference``'s did not, or the reverse."""
    return sorted(set(row["failed_seeds"]) ^ set(reference["failed_seeds"]))


def main() -> int:
    """Evaluate the oracles, write results; exit code 1 when any oracle is below 90%."""
    args = _parse()
    import jax

    import rzjax.tasks as tasks
    from rzjax.tasks.base import MjxTask

    if args.quick:
        args.num_seeds = 8
    names = [t for item in args.tasks for t in item.split(",") if t] or tasks.names(MjxTask)
    seeds = list(range(args.first_seed, args.first_seed + args.num_seeds))
    overrides = parse_overrides(args.set) if args.set else {}
    impls = args.impl
    device = f"{jax.devices()[0].device_kind} ({jax.default_backend()})"
    rows = []
    for name in names:
        reference = None
        for impl in impls:
            row = {"task": name, "impl": impl, "seeds": len(seeds), "device": device,
                   "note": f"overrides {overrides}" if overrides else ""}
            try:
                env = tasks.make(name, **{**overrides, "impl": impl})
                row["episode_length"] = env.episode_length
                res = evaluate(env, seeds)
                row.update(res)
                row["passed"] = res["oracle_success"] >= REQUIRED
                if res["failed_seeds"]:
                    row["note"] += f" failed seeds {res['failed_seeds'][:20]}"
                if reference is None:
                    reference = row
                else:
                    row["seeds_differ"] = seeds_differ(row, reference)
            except Exception as exc:  # a task without an oracle yet: note it and go on
                traceback.print_exc()
                row.update(passed=False, note=f"{type(exc).__name__}: {str(exc)[:200]}")
            rows.append(row)
            print(_fmt(row), flush=True)
            _write(args.out, rows, device, seeds)  # keep finished rows if cut short
    print("\n".join(_fmt(r) for r in rows))
    return 0 if all(r.get("passed") for r in rows) else 1


def _write(out: str, rows: list[dict], device: str, seeds: list[int]) -> None:
    """Write results.csv and results.json under ``out``."""
    write_results(out, FIELDS, rows, {"device": device, "required": REQUIRED,
                                      "baseline": "uniform random actions", "seeds": seeds})


def _fmt(r: dict) -> str:
    name = r["task"] if r.get("impl", "jax") == "jax" else f"{r['task']}[{r['impl']}]"
    if "oracle_success" not in r:
        return f"{name:<20} failed: {r['note']}"
    differ = f"  seeds differing from the first --impl: {r['seeds_differ']}" if (
        "seeds_differ" in r) else ""
    return (f"{name:<20} oracle {r['oracle_success']:6.1%}  random {r['random_success']:6.1%}"
            f"  ({r['seeds']} seeds, first success step {r['mean_first_success_step']:.1f} mean, "
            f"{r['max_first_success_step']} latest, of {r['episode_length']}; success held to "
            f"the end {r['success_at_end']:.0%}; nan {r['nan_episodes']}, "
            f"compile {r['compile_s']:.0f}s)"
            f"  {'PASS' if r['passed'] else 'FAIL'}  {r['note']}{differ}")


if __name__ == "__main__":
    sys.exit(main())
