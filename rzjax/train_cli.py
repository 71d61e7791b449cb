"""``python -m rzjax.train`` (console script ``rzjax-train``): flags -> frozen configs -> ``train``.

A script on top of the library: it parses the flags, builds one ``ExperimentConfig`` per run,
prepares the run folders and calls ``rzjax.train.train`` with the callbacks of
``rzjax.callbacks``. User errors end in one line (``rzjax.cli``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

from rzjax.cli import OneLineParser, run_main
from rzjax.clip.config import model_names
from rzjax.experiment import REWARD_MODES, ExperimentConfig
from rzjax.ppo_config import PPOConfig
from rzjax.registry import names as env_names
from rzjax.run_folder import OptionNames

if TYPE_CHECKING:  # imported where used: rzjax.reward imports brax, which main imports only
    # after run_main has quieted mujoco's import notices
    from rzjax.reward.config import RewardZeroConfig

PROG = "python -m rzjax.train"
# How run-folder messages name their fixes here (the library speaks Python: overwrite=True).
FLAG_NAMES = OptionNames(out="--out", resume="--resume", overwrite="--overwrite")


def finite_float(text: str) -> float:
    """argparse type: a finite float (NaN and inf are refused at the door)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (defaults: the task's PPO config and the paper's shaping values)."""
    from rzjax.reward.config import CLIP_ATTENTION, CLIP_DTYPES, TAU_MODES, RewardZeroConfig

    p = OneLineParser(
        prog=PROG,
        description="Brax PPO with dense, Reward-Zero or dense + Reward-Zero rewards.")
    p.add_argument("--task", default="push_cube", choices=env_names(),
                   help="task (point_mass is a toy test fixture)")
    p.add_argument("--reward", default="dense+zero", choices=REWARD_MODES)
    p.add_argument("--compare", action="store_true",
                   help="run dense and dense+zero over --seeds and plot both (mean +- std)")
    p.add_argument("--steps", type=int, default=None, help="total env steps (task default)")
    p.add_argument("--num-envs", type=int, default=None)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--clip", default="ViT-B-32", choices=model_names())
    g = p.add_argument_group("Reward-Zero")
    g.add_argument("--potential", default="clip_direct", choices=["clip_direct", "vlmrm",
                                                                   "oracle"])
    g.add_argument("--alpha", type=finite_float, default=0.7, help="CLIP-direct goal weight")
    g.add_argument("--beta", type=finite_float, default=0.1,
                   help="completion bonus (paper experiments 0.1; method section 0.5)")
    g.add_argument("--tau", type=finite_float, default=0.7,
                   help="completion-bonus threshold: a value of Phi (absolute) or a fraction of "
                        "the way from Phi(s0) to the goal (relative)")
    g.add_argument("--tau-mode", default=RewardZeroConfig.tau_mode, choices=TAU_MODES,
                   help="absolute: sigma(k (Phi - tau)), the paper's; relative: tau and k read "
                        "on (Phi - Phi(s0)) / tau_span, the potential's rise from start to goal "
                        "measured on the task's stored episodes, so the bonus fires in a CLIP "
                        "potential's range (docs/reward.md)")
    g.add_argument("--k", type=finite_float, default=10.0)
    g.add_argument("--interval", type=int, default=1, help="recompute Phi every N steps")
    g.add_argument("--weight", type=finite_float, default=1.0, help="w in r_env + w*R")
    g.add_argument("--r-base", default="difference", choices=["difference", "potential"])
    g.add_argument("--resolution", type=int, default=None,
                   help="render size fed to CLIP (default: the model's input size)")
    g.add_argument("--no-shadows", action="store_true",
                   help="render the reward's frames without shadows (~1.5x faster rendering)")
    g.add_argument("--goal", action="append", default=[],
                   help="goal sentence (repeat for a prompt ensemble; default: the task's)")
    g.add_argument("--baseline-prompt", action="append", default=[], help="VLM-RM baseline")
    g.add_argument("--vlmrm-alpha", type=finite_float, default=0.5)
    g.add_argument("--clip-dtype", default="auto", choices=CLIP_DTYPES)
    g.add_argument("--clip-attention", default="auto", choices=CLIP_ATTENTION,
                   help="CLIP attention kernel (auto: the fused Pallas kernel on GPU in bf16 "
                        "up to 256 tokens, cuDNN beyond, else XLA)")
    g.add_argument("--chunk-size", type=int, default=None,
                   help="render+embed at most this many envs at once")
    q = p.add_argument_group("PPO (defaults: the task's, from rzjax/registry.py)")
    q.add_argument("--unroll-length", type=int, default=None)
    q.add_argument("--num-minibatches", type=int, default=None)
    q.add_argument("--batch-size", type=int, default=None)
    q.add_argument("--updates-per-batch", type=int, default=None)
    q.add_argument("--learning-rate", type=finite_float, default=None)
    q.add_argument("--entropy-cost", type=finite_float, default=None)
    q.add_argument("--discounting", type=finite_float, default=None)
    q.add_argument("--num-evals", type=int, default=None, help="evaluations (= epochs + 1)")
    q.add_argument("--epoch-eval-envs", type=int, default=None,
                   help="eval envs after every epoch")
    q.add_argument("--hidden", type=int, nargs="+", default=None,
                   help="policy and value MLP hidden sizes")
    o = p.add_argument_group("output")
    o.add_argument("--out", default=None, help="output folder (default runs/<task>)")
    o.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its newest good checkpoint")
    o.add_argument("--overwrite", action="store_true",
                   help="clear an earlier run in the run folder first")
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
    """(PPOConfig, RewardZeroConfig) from parsed flags; bad values raise ValueError.

    The RewardZeroConfig's ``mode`` is left at its default: ``experiment_configs`` sets it
    per run from ``--reward`` / ``--compare``.
    """
    from rzjax.reward.config import RewardZeroConfig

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
    if len(set(args.seeds)) != len(args.seeds):
        raise ValueError(f"--seeds {' '.join(map(str, args.seeds))} repeats a seed; "
                         "each seed is one run folder")
    if any(not g.strip() for g in args.goal):
        raise ValueError("--goal must be a non-empty sentence")
    if args.out is None:
        args.out = f"runs/{args.task}"
    rz = RewardZeroConfig(
        potential=args.potential, alpha=args.alpha, beta=args.beta, tau=args.tau, k=args.k,
        tau_mode=args.tau_mode,
        interval=args.interval, weight=args.weight, r_base=args.r_base,
        resolution=args.resolution, baseline_prompts=tuple(args.baseline_prompt),
        vlmrm_alpha=args.vlmrm_alpha, clip_dtype=args.clip_dtype,
        clip_attention=args.clip_attention, chunk_size=args.chunk_size,
        shadows=not args.no_shadows,
    )
    return ppo, rz


def experiment_configs(args: argparse.Namespace, ppo: PPOConfig,
                       rz: RewardZeroConfig) -> list[ExperimentConfig]:
    """One ``ExperimentConfig`` per (reward mode, seed) the flags ask for."""
    modes = ["dense", "dense+zero"] if args.compare else [args.reward]
    return [ExperimentConfig(task=args.task, ppo=ppo,
                             reward=None if m == "dense" else dataclasses.replace(rz, mode=m),
                             clip=args.clip, goal=tuple(args.goal), seed=seed,
                             final_eval_envs=args.eval_envs,
                             train_metrics=not args.no_train_metrics)
            for m in modes for seed in args.seeds]


def run_dir(out: str, config: ExperimentConfig) -> str:
    """The run folder of ``config`` under ``out``."""
    return os.path.join(out, f"{config.task}_{config.reward_mode.replace('+', '_')}"
                             f"_seed{config.seed}")


def main(argv: list[str] | None = None) -> int:
    """Parse flags, train every requested run; the exit code (2: bad flags or missing CLIP
    weights, 1: another user error, in one line; ``--debug``: traceback). Ctrl-C ends in one
    line naming the last checkpoint."""
    progress: dict = {"checkpointer": None}

    def last_checkpoint() -> str:
        ck = progress["checkpointer"]
        if ck is None or ck.last is None:
            return "no checkpoint was written by this run"
        return f"last checkpoint {ck.last} (continue with --resume)"

    return run_main(lambda a: _run(a, progress), argv, on_interrupt=last_checkpoint)


CPU_ENVS = 128  # more envs on a CPU: a note (a CPU gets no faster per env step)


def _run(argv, progress) -> int:
    from rzjax.registry import ppo_config

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        ppo, rz = configs_from_args(args, ppo_config)
        configs = experiment_configs(args, ppo, rz)
        import jax

        if args.distributed:
            jax.distributed.initialize()
        if args.compilation_cache:
            jax.config.update("jax_compilation_cache_dir", args.compilation_cache)
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
        ppo.validate(jax.device_count())
    except ValueError as e:
        parser.error(str(e))
    from rzjax import callbacks as cbs
    from rzjax import clip as rzclip
    from rzjax import run_folder
    from rzjax import train as tr
    from rzjax.reward.config import describe

    clip = None
    if any(c.uses_clip for c in configs):
        try:
            clip = rzclip.load(args.clip)
        except rzclip.WeightsUnavailableError as e:
            print(f"error: CLIP weights for {args.clip} are not available.\n{e}", file=sys.stderr)
            return 2
    clip_label = None if clip is None else rzclip.describe(clip.config)
    labels = {describe(c.reward, clip_label) for c in configs if c.reward is not None}
    modes_run = sorted({c.reward_mode for c in configs}, key=REWARD_MODES.index)
    print(f"rzjax.train task={args.task} reward={'/'.join(modes_run)} "
          f"reward_model={'/'.join(sorted(labels)) or 'none'} seeds={args.seeds} "
          f"devices={jax.device_count()}")
    if jax.default_backend() == "cpu" and args.task != "point_mass" and ppo.num_envs > CPU_ENVS:
        print(f"note: training {args.task} with {ppo.num_envs} envs on a CPU: MJX runs ~1,400 "
              f"env-steps/s on 2 cores whatever the env count; use a GPU, or try --num-envs 8 "
              f"--steps 512 (docs/training.md, Training without a GPU)", file=sys.stderr)
    env = tr.make_env(args.task)
    starts = []
    lead = jax.process_index() == 0  # multi-host: process 0 alone owns the run folders
    for config in configs:  # every folder is checked before any training starts
        out_dir = run_dir(args.out, config)
        meta = cbs.run_metadata(config, env, describe(config.reward, clip_label))
        if lead:
            start = run_folder.prepare(out_dir, meta, resume=args.resume,
                                       overwrite=args.overwrite, names=FLAG_NAMES)
        else:  # read-only: the same checkpoint process 0 resumes from (a shared --out)
            ckpt = run_folder.newest_good_checkpoint(os.path.join(out_dir, "checkpoints"),
                                                     log=lambda m: None) if args.resume \
                else (None, 0)
            start = run_folder.ResumePoint(*ckpt, [], None)
        starts.append((out_dir, start))
    results: dict[str, list] = {m: [] for m in modes_run}
    for config, (out_dir, start) in zip(configs, starts, strict=True):
        ckpt = cbs.Checkpointer(os.path.join(out_dir, "checkpoints"))
        progress["checkpointer"] = ckpt
        callbacks = [cbs.RunFolder(out_dir, start), ckpt]
        if not args.no_progress:
            callbacks.append(cbs.ProgressBar())
        res = tr.train(config, callbacks, env=env, clip_model=clip,
                       restore=(start.checkpoint, start.step))
        results[config.reward_mode].append(res)
    if len(configs) > 1 and lead:
        from rzjax import plots

        title = (f"{args.task}: {' vs '.join(modes_run)} ({len(args.seeds)} seeds; "
                 f"{'/'.join(sorted(labels)) or 'dense'})")
        path = plots.plot_compare({m: [r.metrics for r in rs] for m, rs in results.items()},
                                  os.path.join(args.out, "compare.png"), title)
        summary = {m: [r.final_eval for r in rs] for m, rs in results.items()}
        run_folder.atomic_write_json(os.path.join(args.out, "compare_summary.json"), summary)
        print(f"comparison plot: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
