"""PPO training throughput with Reward-Zero, through ``rzjax.train.train`` (same run, same card).

Steady-state env-steps/s of Brax PPO on push_cube at 4096 envs:
  - dense only (the baseline),
  - dense + Reward-Zero at interval 25 (paper setting) and at interval 1 (every step),
  with the full ViT-B/32 configuration (RANDOM weights: same FLOPs, labelled) at 224 px;
  ratios vs dense (sps ratio and wall-time ratio = dense sps / row sps).
Learning (success vs steps and time, dense vs dense + Reward-Zero) is bench/learning.py.

    python bench/train_throughput.py                     # GPU
    python bench/train_throughput.py --rows zero1
    python bench/train_throughput.py --quick             # CPU smoke test (toy task, tiny CLIP)

Writes results/train_throughput/{throughput.csv,throughput.json} and prints a table.
"""

from __future__ import annotations

import argparse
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
    ap.add_argument("--out", default="results/train_throughput")
    return ap.parse_args()


def _device() -> str:
    import jax

    d = jax.devices()[0]
    return f"{jax.device_count()}x {getattr(d, 'device_kind', d.platform)}"


def throughput(args) -> list[dict]:
    """Part 1 rows, dense first (the ratios' baseline)."""
    from ppo_sps import measure_ppo_sps, random_weight_clip

    from rzjax.experiment import ExperimentConfig
    from rzjax.reward import RewardZeroConfig, describe
    from rzjax.tasks import make, ppo_config

    env = make(args.task)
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
        rz = None
        if mode != "dense":
            rz = RewardZeroConfig(interval=interval, resolution=args.resolution,
                                  chunk_size=args.chunk_size, clip_attention=args.clip_attention,
                                  shadows=not args.no_shadows)
        row = {"row": name, "reward": mode, "interval": interval or "",
               "reward_model": (f"{label}, attention {args.clip_attention}"
                                f"{', no shadows' if args.no_shadows else ''}"
                                if mode != "dense" else describe(None)),
               "resolution": args.resolution if mode != "dense" else "",
               "num_envs": ppo.num_envs, "device": _device(), "note": ""}
        try:
            config = ExperimentConfig(task=args.task, ppo=ppo, reward=rz)
            r = measure_ppo_sps(config, clip_model=clip, env=env,
                                updates_per_epoch=args.updates_per_epoch)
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


def _write(out: str, name: str, rows: list[dict]):
    os.makedirs(out, exist_ok=True)
    from rzjax import atomic  # local: bench sets XLA flags before rzjax loads

    atomic.write_rows(os.path.join(out, f"{name}.csv"), rows, FIELDS)
    atomic.write_text(os.path.join(out, f"{name}.json"),
                      json.dumps({"rows": rows, "host": platform.node()}, indent=2))


def main() -> int:
    """Run the requested parts; print the table."""
    args = _parse()
    if args.quick:
        args.task, args.envs, args.resolution, args.updates_per_epoch = "point_mass", 16, 32, 3
    rows = throughput(args)
    if rows:
        print(f"\n{'row':8s} {'reward':11s} {'int':>4s} {'env-steps/s':>12s} {'vs dense':>9s} "
              f"{'wall x':>7s}  device / model")
        for r in rows:
            print(f"{r['row']:8s} {r['reward']:11s} {r['interval']!s:>4s} "
                  f"{r.get('env_steps_per_s', 'FAIL')!s:>12s} "
                  f"{r.get('sps_ratio_vs_dense', '')!s:>9s} "
                  f"{r.get('wall_ratio_vs_dense', '')!s:>7s}  {r['device']} / {r['reward_model']}"
                  f" {r['note']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
