"""Full PPO training throughput with Reward-Zero, and the oracle-potential shaping check.

Part 1 (same run, same card): steady-state env-steps/s of Brax PPO on push_cube at 4096 envs
  - dense only (the baseline),
  - dense + Reward-Zero at interval 25 (paper setting) and at interval 1 (every step),
  with the full ViT-B/32 configuration (RANDOM weights: same FLOPs, labelled) at 224 px;
  ratios vs dense (sps ratio and wall-time ratio = dense sps / row sps).
  Goals on H100 (issue 5): >= 20k env-steps/s at interval 1; <= 1.15x dense wall at interval 25.
Part 2: dense vs dense + oracle-shaped reward (Phi = task progress, no CLIP), 3 seeds, eval
  curves (success_once etc.) with mean +- std bands in one plot.

    python bench/train_throughput.py                     # GPU: both parts
    python bench/train_throughput.py --skip-oracle       # part 1 only
    python bench/train_throughput.py --rows zero1 --skip-oracle
    python bench/train_throughput.py --quick             # CPU smoke test (toy task, tiny CLIP)

Writes results/train_throughput/{throughput.csv,throughput.json,oracle_compare.png,
oracle_summary.json} and prints a table.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import platform
import sys
import traceback

ROWS = {  # name -> (reward mode, interval)
    "dense": ("dense", None),
    "zero25": ("dense+zero", 25),
    "zero1": ("dense+zero", 1),
}
FIELDS = ["row", "reward", "interval", "reward_model", "resolution", "num_envs",
          "env_steps_per_s", "sps_ratio_vs_dense", "wall_ratio_vs_dense", "first_epoch_s",
          "steps", "device", "note"]


def _parse():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="CPU smoke test: toy task, tiny CLIP")
    ap.add_argument("--task", default="push_cube")
    ap.add_argument("--envs", type=int, default=4096)
    ap.add_argument("--clip", default="ViT-B-32", help="architecture (random weights)")
    ap.add_argument("--resolution", type=int, default=224)
    ap.add_argument("--rows", default="dense,zero25,zero1")
    ap.add_argument("--updates-per-epoch", type=int, default=20)
    ap.add_argument("--clip-attention", default="auto",
                    help="CLIP attention kernel: auto, xla, cudnn or pallas")
    ap.add_argument("--chunk-size", type=int, default=None, help="render+embed chunk (memory)")
    ap.add_argument("--no-shadows", action="store_true", help="reward frames without shadows")
    ap.add_argument("--skip-oracle", action="store_true")
    ap.add_argument("--skip-throughput", action="store_true")
    ap.add_argument("--oracle-steps", type=int, default=None, help="default: task PPO default")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--oracle-groups", default="dense,dense+oracle",
                    help="groups to train (the plot uses every group found under --out); "
                         "'' = plot only")
    ap.add_argument("--out", default="results/train_throughput")
    return ap.parse_args()


def _device() -> str:
    import jax

    d = jax.devices()[0]
    return f"{jax.device_count()}x {getattr(d, 'device_kind', d.platform)}"


def throughput(args) -> list[dict]:
    """Part 1 rows, dense first (the ratios' baseline)."""
    from rzjax.ppo_config import ppo_config
    from rzjax.reward import RewardZero, RewardZeroConfig
    from rzjax.throughput import measure_ppo_sps, random_weight_clip
    from rzjax.train import make_env

    env = make_env(args.task)
    ppo = ppo_config(args.task, num_envs=args.envs) if not args.quick else ppo_config(
        "point_mass", num_envs=16, num_minibatches=4, unroll_length=5,
        num_updates_per_batch=1, policy_hidden=(16,), value_hidden=(16,))
    if args.quick:
        from rzjax import clip as rzclip

        clip = rzclip.tiny_random(0)
        label = rzclip.describe(clip.config)
    else:
        clip = random_weight_clip(args.clip)
        label = f"{args.clip} architecture, RANDOM WEIGHTS (throughput only; same FLOPs)"
    rows, dense_sps = [], None
    for name in [r for r in args.rows.split(",") if r]:
        if name not in ROWS:
            raise SystemExit(f"unknown row {name!r}; valid: {', '.join(ROWS)}")
        mode, interval = ROWS[name]
        wrap = None
        if mode != "dense":
            cfg = RewardZeroConfig(interval=interval, resolution=args.resolution,
                                   chunk_size=args.chunk_size, clip_attention=args.clip_attention,
                                   shadows=not args.no_shadows)
            wrap = RewardZero.create(env, clip=clip, config=cfg).wrap_env_fn()
        row = {"row": name, "reward": mode, "interval": interval or "",
               "reward_model": (f"{label}, attention {args.clip_attention}"
                                f"{', no shadows' if args.no_shadows else ''}"
                                if mode != "dense" else "none"),
               "resolution": args.resolution if mode != "dense" else "",
               "num_envs": ppo.num_envs, "device": _device(), "note": ""}
        try:
            r = measure_ppo_sps(env, wrap, ppo, updates_per_epoch=args.updates_per_epoch)
            row.update(env_steps_per_s=round(r["env_steps_per_s"], 1), steps=r["steps"],
                       first_epoch_s=round(r["first_epoch_s"], 1))
            if name == "dense":
                dense_sps = r["env_steps_per_s"]
            if dense_sps:
                row["sps_ratio_vs_dense"] = round(r["env_steps_per_s"] / dense_sps, 3)
                row["wall_ratio_vs_dense"] = round(dense_sps / r["env_steps_per_s"], 3)
        except Exception as e:  # report the failure and keep measuring the other rows
            row["note"] = f"{type(e).__name__}: {str(e)[:200]}"
            traceback.print_exc()
        rows.append(row)
        print(row, flush=True)
        _write(args.out, "throughput", rows)
    return rows


def oracle_compare(args) -> dict:
    """Part 2: dense vs dense + oracle-progress shaping over seeds, one plot.

    Runs the groups named by ``--oracle-groups`` (separate processes can each run one group
    into the same ``--out``), then plots every group found on disk.
    """
    from rzjax import plots
    from rzjax.logging_utils import read_csv
    from rzjax.ppo_config import ppo_config
    from rzjax.reward import RewardZeroConfig
    from rzjax.train import train_one

    task = "point_mass" if args.quick else args.task
    over = {"num_evals": 4, "num_eval_envs": 4, "num_envs": 16, "num_minibatches": 4,
            "unroll_length": 5, "num_timesteps": 3000, "policy_hidden": (16,),
            "value_hidden": (16,)} if args.quick else {"num_evals": 11}
    if args.oracle_steps:
        over["num_timesteps"] = args.oracle_steps
    ppo = ppo_config(task, **over)
    rz = RewardZeroConfig(potential="oracle")
    groups = {"dense": "dense", "dense+oracle": "dense+zero"}  # plot label -> reward mode
    wanted = [g for g in args.oracle_groups.split(",") if g]
    if unknown := set(wanted) - set(groups):
        raise SystemExit(f"unknown --oracle-groups {sorted(unknown)}; valid: {list(groups)}")

    def run_dir(key, seed):
        return os.path.join(args.out, "oracle", f"{task}_{key}_seed{seed}")

    for key in wanted:
        for seed in args.seeds:
            train_one(task, groups[key], ppo, rz, None, seed, run_dir(key, seed),
                      label="oracle progress (ground truth, not CLIP)",
                      final_eval_envs=8 if args.quick else 64, show_progress=False)
    curves, finals = {}, {}
    for key in groups:
        done = [s for s in args.seeds
                if os.path.exists(os.path.join(run_dir(key, s), "final.json"))]
        if not done:
            print(f"oracle comparison: no finished {key} runs under {args.out}/oracle")
            continue
        curves[key] = [read_csv(os.path.join(run_dir(key, s), "metrics.csv")) for s in done]
        finals[key] = []
        for s in done:
            with open(os.path.join(run_dir(key, s), "final.json")) as f:
                finals[key].append(json.load(f))
    if len(curves) < len(groups):
        return {}
    path = plots.plot_compare(curves, os.path.join(args.out, "oracle_compare.png"),
                              f"{task}: dense vs dense + oracle-shaped Reward-Zero "
                              f"({max(map(len, curves.values()))} seeds, {_device()})")
    summary = {k: {m: [f[m] for f in v] for m in ("success_once", "success_at_end", "return")}
               for k, v in finals.items()}
    with open(os.path.join(args.out, "oracle_summary.json"), "w") as f:
        json.dump({"task": task, "ppo": dataclasses.asdict(ppo), "finals": summary,
                   "device": _device()}, f, indent=2)
    print(f"oracle comparison: {path}")
    for k, v in summary.items():
        print(f"  {k:14s} success_once {v['success_once']}  return "
              f"{[round(x, 2) for x in v['return']]}")
    return summary


def _write(out: str, name: str, rows: list[dict]):
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, f"{name}.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS, restval="")
        w.writeheader()
        w.writerows(rows)
    with open(os.path.join(out, f"{name}.json"), "w") as f:
        json.dump({"rows": rows, "host": platform.node()}, f, indent=2)


def main() -> int:
    """Run the requested parts; print the table."""
    args = _parse()
    if args.quick:
        args.task, args.envs, args.resolution, args.updates_per_epoch = "point_mass", 16, 32, 3
        args.seeds = args.seeds[:1]
    rows = [] if args.skip_throughput else throughput(args)
    if rows:
        print(f"\n{'row':8s} {'reward':11s} {'int':>4s} {'env-steps/s':>12s} {'vs dense':>9s} "
              f"{'wall x':>7s}  device / model")
        for r in rows:
            print(f"{r['row']:8s} {r['reward']:11s} {r['interval']!s:>4s} "
                  f"{r.get('env_steps_per_s', 'FAIL')!s:>12s} "
                  f"{r.get('sps_ratio_vs_dense', '')!s:>9s} "
                  f"{r.get('wall_ratio_vs_dense', '')!s:>7s}  {r['device']} / {r['reward_model']}"
                  f" {r['note']}")
    if not args.skip_oracle:
        oracle_compare(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
