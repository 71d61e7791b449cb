"""Flags of ``python -m rzjax.train`` and their translation into frozen configs."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence

from rzjax.ppo_config import PPOConfig
from rzjax.reward.config import CLIP_ATTENTION, CLIP_DTYPES, RewardZeroConfig


def _task_names() -> list[str]:
    from rzjax.ppo_config import names

    return names()


def build_parser(clip_names: Sequence[str], modes: Sequence[str]) -> argparse.ArgumentParser:
    """The argument parser (defaults: the task's PPO config and the paper's shaping values)."""
    p = argparse.ArgumentParser(
        prog="python -m rzjax.train",
        description="Brax PPO with dense, Reward-Zero or dense + Reward-Zero rewards.")
    p.add_argument("--task", default="push_cube", choices=_task_names(),
                   help="task (point_mass is a toy test fixture)")
    p.add_argument("--reward", default="dense+zero", choices=modes)
    p.add_argument("--compare", action="store_true",
                   help="run dense and dense+zero over --seeds and plot both (mean +- std)")
    p.add_argument("--steps", type=int, default=None, help="total env steps (task default)")
    p.add_argument("--num-envs", type=int, default=None)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--clip", default="ViT-B-32", choices=clip_names)
    g = p.add_argument_group("Reward-Zero")
    g.add_argument("--potential", default="clip_direct", choices=["clip_direct", "vlmrm",
                                                                   "oracle"])
    g.add_argument("--alpha", type=float, default=0.7, help="CLIP-direct goal weight")
    g.add_argument("--beta", type=float, default=0.1,
                   help="completion bonus (paper experiments 0.1; method section 0.5)")
    g.add_argument("--tau", type=float, default=0.7)
    g.add_argument("--k", type=float, default=10.0)
    g.add_argument("--interval", type=int, default=1, help="recompute Phi every N steps")
    g.add_argument("--weight", type=float, default=1.0, help="w in r_env + w*R")
    g.add_argument("--r-base", default="difference", choices=["difference", "potential"])
    g.add_argument("--resolution", type=int, default=None,
                   help="render size fed to CLIP (default: the model's input size)")
    g.add_argument("--no-shadows", action="store_true",
                   help="render the reward's frames without shadows (~1.5x faster rendering)")
    g.add_argument("--goal", action="append", default=[],
                   help="goal sentence (repeat for a prompt ensemble; default: the task's)")
    g.add_argument("--baseline-prompt", action="append", default=[], help="VLM-RM baseline")
    g.add_argument("--vlmrm-alpha", type=float, default=0.5)
    g.add_argument("--clip-dtype", default="auto", choices=CLIP_DTYPES)
    g.add_argument("--clip-attention", default="auto", choices=CLIP_ATTENTION,
                   help="CLIP attention kernel (auto: the fused Pallas kernel on GPU in bf16 "
                        "up to 256 tokens, cuDNN beyond, else XLA)")
    g.add_argument("--chunk-size", type=int, default=None,
                   help="render+embed at most this many envs at once")
    q = p.add_argument_group("PPO (defaults from rzjax/ppo_config.py)")
    q.add_argument("--unroll-length", type=int, default=None)
    q.add_argument("--num-minibatches", type=int, default=None)
    q.add_argument("--batch-size", type=int, default=None)
    q.add_argument("--updates-per-batch", type=int, default=None)
    q.add_argument("--learning-rate", type=float, default=None)
    q.add_argument("--entropy-cost", type=float, default=None)
    q.add_argument("--discounting", type=float, default=None)
    q.add_argument("--num-evals", type=int, default=None, help="evaluations (= epochs + 1)")
    q.add_argument("--epoch-eval-envs", type=int, default=None,
                   help="eval envs after every epoch")
    q.add_argument("--hidden", type=int, nargs="+", default=None,
                   help="policy and value MLP hidden sizes")
    o = p.add_argument_group("output")
    o.add_argument("--out", default=None, help="output folder (default runs/<task>)")
    o.add_argument("--resume", action="store_true", help="continue from the newest checkpoint")
    o.add_argument("--eval-envs", type=int, default=64, help="envs of the final evaluation")
    o.add_argument("--no-train-metrics", action="store_true",
                   help="skip the per-update host callback with training-episode metrics")
    o.add_argument("--no-progress", action="store_true", help="no tqdm bar")
    o.add_argument("--compilation-cache", default=None, metavar="DIR",
                   help="JAX persistent compilation cache (later seeds / reruns skip XLA compile)")
    o.add_argument("--distributed", action="store_true",
                   help="call jax.distributed.initialize() first (multi-host)")
    return p


def configs_from_args(
    args: argparse.Namespace, ppo_config: Callable[..., PPOConfig]
) -> tuple[PPOConfig, RewardZeroConfig]:
    """(PPOConfig, RewardZeroConfig) from parsed flags; bad values raise ValueError."""
    over = {
        "num_timesteps": args.steps, "num_envs": args.num_envs,
        "unroll_length": args.unroll_length, "num_minibatches": args.num_minibatches,
        "batch_size": args.batch_size, "num_updates_per_batch": args.updates_per_batch,
        "learning_rate": args.learning_rate, "entropy_cost": args.entropy_cost,
        "discounting": args.discounting, "num_evals": args.num_evals,
        "num_eval_envs": args.epoch_eval_envs,
    }
    if args.hidden:
        over["policy_hidden"] = over["value_hidden"] = tuple(args.hidden)
    over = {k: v for k, v in over.items() if v is not None}
    ppo = ppo_config(args.task, **over)
    if ppo.num_timesteps < 1:
        raise ValueError(f"--steps must be >= 1, got {ppo.num_timesteps}")
    if args.eval_envs < 1:
        raise ValueError(f"--eval-envs must be >= 1, got {args.eval_envs}")
    if args.out is None:
        args.out = f"runs/{args.task}"
    rz = RewardZeroConfig(
        potential=args.potential, alpha=args.alpha, beta=args.beta, tau=args.tau, k=args.k,
        interval=args.interval, weight=args.weight, r_base=args.r_base,
        resolution=args.resolution, baseline_prompts=tuple(args.baseline_prompt),
        vlmrm_alpha=args.vlmrm_alpha, clip_dtype=args.clip_dtype,
        clip_attention=args.clip_attention, chunk_size=args.chunk_size,
        shadows=not args.no_shadows,
        mode="zero" if args.reward == "zero" else "dense+zero",
    )
    return ppo, rz
