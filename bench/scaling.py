"""Multi-GPU scaling of PPO training with and without Reward-Zero (one run per machine).

For n = 1, 2, 4, 8 local devices (as many as present) Brax PPO runs with ``max_devices_per_host
= n`` and ``--envs-per-device`` envs on every device (weak scaling: the env batch is split per
device, CLIP parameters and the render scene are replicated, each device renders and embeds its
own envs). Rows: dense and dense + Reward-Zero (ViT-B/32 architecture, RANDOM weights = same
FLOPs, labelled). Efficiency = sps(n) / (n * sps(1)) of the same reward mode.

    python bench/scaling.py                              # GPU machine with several cards
    python bench/scaling.py --interval 25 --devices 1,2,4,8
    python bench/scaling.py --quick                      # CPU: 4 fake host devices, toy task

Writes results/scaling/{scaling.csv,scaling.json} and prints a table.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import traceback

FIELDS = ["reward", "devices", "num_envs", "envs_per_device", "env_steps_per_s",
          "efficiency_vs_linear", "speedup_vs_1", "interval", "reward_model", "device", "note"]


def _parse():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="CPU: 4 fake devices, toy task")
    ap.add_argument("--task", default="push_cube")
    ap.add_argument("--envs-per-device", type=int, default=4096)
    ap.add_argument("--devices", default="1,2,4,8")
    ap.add_argument("--rewards", default="dense,dense+zero")
    ap.add_argument("--interval", type=int, default=1)
    ap.add_argument("--clip", default="ViT-B-32")
    ap.add_argument("--resolution", type=int, default=224)
    ap.add_argument("--chunk-size", type=int, default=None)
    ap.add_argument("--updates-per-epoch", type=int, default=10)
    ap.add_argument("--out", default="results/scaling")
    return ap.parse_args()


def main() -> int:
    """Measure every (reward, device count) row; print the table."""
    args = _parse()
    if args.quick and "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS",
                                                                                  ""):
        # Fake CPU devices must be configured before JAX starts: re-run in a child process.
        env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS=(
            os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"))
        return subprocess.call([sys.executable, *sys.argv], env=env)
    import jax
    from ppo_sps import measure_ppo_sps, random_weight_clip

    from rzjax.experiment import ExperimentConfig
    from rzjax.reward import RewardZeroConfig, describe
    from rzjax.tasks import make, ppo_config

    if args.quick:
        args.task, args.envs_per_device, args.resolution, args.updates_per_epoch = (
            "point_mass", 8, 32, 3)
    present = jax.local_device_count()
    counts = [n for n in (int(x) for x in args.devices.split(",")) if n <= present]
    kind = getattr(jax.devices()[0], "device_kind", jax.devices()[0].platform)
    env = make(args.task)
    if args.quick:
        from rzjax import clip as rzclip

        clip = rzclip.tiny_random(0)
        label = rzclip.describe(clip.config)
    else:
        clip = random_weight_clip(args.clip)
        label = f"{args.clip} architecture, RANDOM WEIGHTS (throughput only; same FLOPs)"
    rows = []
    for reward in args.rewards.split(","):
        rz = None
        if reward != "dense":
            rz = RewardZeroConfig(interval=args.interval, resolution=args.resolution,
                                  chunk_size=args.chunk_size)
        base = None
        for n in counts:
            num_envs = n * args.envs_per_device
            over = {"num_envs": num_envs}
            if args.quick:
                over.update(num_minibatches=4, unroll_length=5, num_updates_per_batch=1,
                            policy_hidden=(16,), value_hidden=(16,))
            ppo = ppo_config(args.task, **over)
            row = {"reward": reward, "devices": n, "num_envs": num_envs,
                   "envs_per_device": args.envs_per_device,
                   "interval": args.interval if reward != "dense" else "",
                   "reward_model": label if reward != "dense" else describe(None),
                   "device": f"{n}x {kind}", "note": ""}
            try:
                config = ExperimentConfig(task=args.task, ppo=ppo, reward=rz, max_devices=n)
                r = measure_ppo_sps(config, clip_model=clip, env=env,
                                    updates_per_epoch=args.updates_per_epoch)
                sps = r["env_steps_per_s"]
                base = base or (sps if n == 1 else None)
                row["env_steps_per_s"] = round(sps, 1)
                if base:
                    row["speedup_vs_1"] = round(sps / base, 3)
                    row["efficiency_vs_linear"] = round(sps / (n * base), 3)
            except Exception as e:  # keep measuring the other rows
                row["note"] = f"{type(e).__name__}: {str(e)[:200]}"
                traceback.print_exc()
            rows.append(row)
            print(row, flush=True)
            _write(args.out, rows)
    print(f"\n{'reward':11s} {'GPUs':>4s} {'envs':>7s} {'env-steps/s':>12s} {'speedup':>8s} "
          f"{'eff.':>6s}  device")
    for r in rows:
        print(f"{r['reward']:11s} {r['devices']:>4d} {r['num_envs']:>7d} "
              f"{r.get('env_steps_per_s', 'FAIL')!s:>12s} {r.get('speedup_vs_1', '')!s:>8s} "
              f"{r.get('efficiency_vs_linear', '')!s:>6s}  {r['device']} {r['note']}")
    return 0


def _write(out: str, rows: list[dict]):
    os.makedirs(out, exist_ok=True)
    from rzjax import atomic  # local: bench sets XLA flags before rzjax loads

    atomic.write_rows(os.path.join(out, "scaling.csv"), rows, FIELDS)
    atomic.write_text(os.path.join(out, "scaling.json"), json.dumps(rows, indent=2))


if __name__ == "__main__":
    sys.exit(main())
