"""The flags of ``python -m rzjax.train``: one table from flags to config fields.

Every default lives in a config dataclass (``PPOConfig`` via the task's tuned settings,
``RewardZeroConfig``, ``ExperimentConfig``): a config flag defaults to "not given" (None) and
``--help`` prints the dataclass value (``rzjax.cli.HelpFormatter``). ``flag_overrides`` turns
the flags given, then ``--set SCOPE.FIELD=VALUE``, into ``rzjax.overrides``' ``{scope:
{field: value}}``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from typing import Any

from rzjax.cli import OneLineParser
from rzjax.clip.config import model_names
from rzjax.experiment import ExperimentConfig
from rzjax.overrides import SCOPES, parse_overrides
from rzjax.ppo_config import PPOConfig

__all__ = ["PPO_FLAGS", "PROG", "REWARD_FLAGS", "build_parser", "finite_float",
           "flag_overrides"]

PROG = "python -m rzjax.train"


def finite_float(text: str) -> float:
    """argparse type: a finite float (NaN and inf are refused at the door)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite")
    return value


def _reward_defaults() -> dict[str, Any]:
    from rzjax.reward.config import RewardZeroConfig

    return {f.name: f.default for f in dataclasses.fields(RewardZeroConfig)}


def _ppo_default(field: str) -> str:
    """A PPO field's default as ``--help`` shows it: one value, or each task's."""
    from rzjax.tasks import names, ppo_config

    values = {t: getattr(ppo_config(t), field) for t in names()}
    if len(set(map(repr, values.values()))) == 1:
        return str(next(iter(values.values())))
    return "the task's: " + ", ".join(f"{t} {v}" for t, v in values.items())


# Flags that set one config field: (flags, scope, field, help). ``--set`` reaches the rest.
PPO_FLAGS = (
    (("--steps", "--total-timesteps", "--num-timesteps"), "num_timesteps",
     "total env steps (Brax rounds up to whole epochs; the run says by how much)"),
    (("--num-envs",), "num_envs", "parallel training envs"),
    (("--unroll-length",), "unroll_length", "env steps per env per rollout"),
    (("--num-minibatches",), "num_minibatches", "minibatches per PPO update"),
    (("--batch-size",), "batch_size", "rollouts per minibatch (None: num_envs / minibatches)"),
    (("--updates-per-batch",), "num_updates_per_batch", "PPO epochs over each batch"),
    (("--learning-rate",), "learning_rate", "Adam learning rate"),
    (("--entropy-cost",), "entropy_cost", "entropy bonus weight"),
    (("--discounting", "--gamma"), "discounting", "discount factor gamma"),
    (("--gae-lambda",), "gae_lambda", "GAE lambda"),
    (("--clipping-epsilon",), "clipping_epsilon", "PPO ratio clip"),
    (("--max-grad-norm",), "max_grad_norm", "gradient-norm clip"),
    (("--reward-scaling",), "reward_scaling", "reward multiplier inside PPO"),
    (("--num-evals",), "num_evals", "evaluations (= epochs + 1)"),
    (("--eval-envs",), "num_eval_envs", "episodes of every evaluation during training"),
    (("--num-resets-per-eval",), "num_resets_per_eval",
     "fresh initial states per epoch (0: replay each env's first)"),
)
REWARD_FLAGS = (
    ("--alpha", "alpha", "CLIP-direct goal weight"),
    ("--beta", "beta", "completion bonus (paper experiments 0.1; method section 0.5)"),
    ("--tau", "tau", "completion threshold of sigma(k (Phi - tau)): a value of Phi "
     "(--tau-mode absolute) or a fraction of the way from Phi(s0) to the goal (relative)"),
    ("--k", "k", "completion steepness"),
    ("--interval", "interval", "recompute Phi every N steps (paper 25)"),
    ("--weight", "weight", "w in r_env + w*R"),
    ("--resolution", "resolution", "render size fed to CLIP (None: the model's input size)"),
    ("--vlmrm-alpha", "vlmrm_alpha", "VLM-RM projection strength"),
    ("--chunk-size", "chunk_size", "render+embed at most this many envs at once (None: all)"),
)


def _field_type(cls: type, field: str):
    import typing

    hint = typing.get_type_hints(cls)[field]
    kinds = {a for a in typing.get_args(hint) if a is not type(None)} or {hint}
    return finite_float if float in kinds else int if int in kinds else str


def _metavar(flag: str) -> str:
    return flag.lstrip("-").upper().replace("-", "_")


def _episode_length_default() -> str:
    from rzjax import tasks

    lengths = {t: tasks.default_config(t).episode_length for t in tasks.names()}
    return "the task's: " + ", ".join(f"{t} {n}" for t, n in lengths.items())


def _add(group, *flags, default_text: Any = None, **kwargs) -> argparse.Action:
    action = group.add_argument(*flags, **kwargs)
    if default_text is not None:
        action.default_text = default_text
    return action


def build_parser() -> argparse.ArgumentParser:
    """The argument parser; every config flag defaults to "not given" (None)."""
    from rzjax.reward.config import (
        CLIP_ATTENTION,
        CLIP_DTYPES,
        POTENTIALS,
        R_BASES,
        REWARD_MODES,
        TAU_MODES,
        RewardZeroConfig,
    )
    from rzjax.tasks import names as env_names
    from rzjax.video_callback import VIDEO_DEFAULTS
    from rzjax.videos import DEFAULT_SIZE
    from rzjax.wandb_logger import WANDB_DEFAULTS, WANDB_MODES

    rz = _reward_defaults()
    p = OneLineParser(
        prog=PROG,
        description="Brax PPO with dense, Reward-Zero or dense + Reward-Zero rewards.",
        epilog="Every field of PPOConfig, the task's config and RewardZeroConfig can be set "
               "with --set SCOPE.FIELD=VALUE (docs/training.md has the list and the names "
               "Brax, CleanRL and ManiSkill use).")
    _add(p, "--task", choices=env_names(), default_text=ExperimentConfig.task,
         help="task (point_mass is a toy test fixture)")
    _add(p, "--reward", choices=REWARD_MODES,
         default_text=f"{RewardZeroConfig.mode} (RewardZeroConfig.mode); with --config the "
                      "recorded run's",
         help="dense (the task's reward alone), zero (Reward-Zero alone) or dense+zero. The "
              "Python API defaults to dense (ExperimentConfig.reward=None: no reward model "
              "unless one is passed); this command, made to train the method, to Reward-Zero")
    p.add_argument("--compare", action="store_true",
                   help="run dense and dense+zero over --seeds and plot both (mean +- std)")
    _add(p, "--seeds", type=int, nargs="+", default_text=ExperimentConfig.seed,
         help="PPO seeds, one run folder each")
    _add(p, "--clip", choices=model_names(), default_text=ExperimentConfig.clip,
         help="CLIP model (tiny-random: RANDOM WEIGHTS, a pipeline check)")
    p.add_argument("--config", metavar="RUN_DIR|metadata.json",
                   help="start from the settings a run recorded (flags and --set change them)")
    p.add_argument("--set", action="append", default=[], metavar="SCOPE.FIELD=VALUE",
                   help="set any config field, e.g. ppo.gae_lambda=0.95, task.episode_length=100"
                        f", reward.beta=0.5 (scopes: {', '.join(SCOPES)}; repeatable; after "
                        "the flags)")
    g = p.add_argument_group("Reward-Zero (RewardZeroConfig)")
    _add(g, "--potential", choices=POTENTIALS, default_text=rz["potential"],
         help="Phi: CLIP-direct, VLM-RM (needs --baseline-prompt), caption or the oracle "
              "(ground-truth progress, no CLIP)")
    for flag, field, text in REWARD_FLAGS:
        _add(g, flag, type=_field_type(RewardZeroConfig, field), default_text=str(rz[field]),
             metavar=_metavar(flag), help=text)
    _add(g, "--tau-mode", choices=TAU_MODES, default_text=rz["tau_mode"],
         help="absolute: sigma(k (Phi - tau)), the paper's; relative: tau and k read on "
              "(Phi - Phi(s0)) / tau_span, the potential's rise from start to goal measured on "
              "the task's stored episodes, so the bonus fires in a CLIP potential's range "
              "(docs/reward.md)")
    _add(g, "--r-base", choices=R_BASES, default_text=rz["r_base"],
         help="difference: Phi_t - Phi_t-1; potential: Phi_t")
    g.add_argument("--no-shadows", action="store_true",
                   help="render the reward's frames without shadows (~1.5x faster rendering)")
    _add(g, "--goal", action="append", default_text="the task's sentence",
         help="goal sentence (repeat for a prompt ensemble)")
    _add(g, "--baseline-prompt", action="append", default_text="none",
         help="VLM-RM baseline sentence (repeatable)")
    _add(g, "--clip-dtype", choices=CLIP_DTYPES, default_text=rz["clip_dtype"],
         help="CLIP compute dtype (auto: bfloat16 on GPU, else float32)")
    _add(g, "--clip-attention", choices=CLIP_ATTENTION, default_text=rz["clip_attention"],
         help="CLIP attention kernel (auto: the fused Pallas kernel on GPU in bf16 up to 256 "
              "tokens, cuDNN beyond, else XLA)")
    q = p.add_argument_group("PPO (PPOConfig; defaults: the task's, rzjax.tasks.registry)")
    for flags, field, text in PPO_FLAGS:
        _add(q, *flags, type=_field_type(PPOConfig, field), default_text=_ppo_default(field),
             dest=field, metavar=_metavar(flags[0]), help=text)
    _add(q, "--hidden", type=int, nargs="+", default_text=_ppo_default("policy_hidden"),
         help="policy and value MLP hidden sizes")
    _add(q, "--episode-length", type=int, default_text=_episode_length_default(),
         metavar="N", help="control steps per episode (task.episode_length)")
    o = p.add_argument_group("output")
    _add(o, "--out", default_text="runs/<task>", help="output folder (one run folder per run)")
    o.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its newest good checkpoint")
    o.add_argument("--overwrite", action="store_true",
                   help="clear an earlier run in the run folder first")
    _add(o, "--final-eval-envs", type=int, default_text=ExperimentConfig.final_eval_envs,
         help="episodes of the final evaluation")
    o.add_argument("--no-video", action="store_true",
                   help="no rollout videos (default: one at the end, in <run>/videos)")
    o.add_argument("--video-every", type=int, default=VIDEO_DEFAULTS["every"], metavar="K",
                   help="also film after every K-th epoch (0: only at the end)")
    o.add_argument("--video-episodes", type=int, default=VIDEO_DEFAULTS["episodes"],
                   metavar="N", help="episodes per video, side by side")
    _add(o, "--video-size", type=int, metavar="PIXELS",
         default_text=f"the reward's frame size, else {DEFAULT_SIZE}",
         help="video frame side")
    o.add_argument("--wandb", action="store_true",
                   help="also log to Weights & Biases (pip install 'rzjax[wandb]')")
    o.add_argument("--wandb-project", default=WANDB_DEFAULTS["project"], help="W&B project")
    o.add_argument("--wandb-mode", default=WANDB_DEFAULTS["mode"], choices=WANDB_MODES,
                   help="W&B mode (offline: write locally, sync later with wandb sync)")
    o.add_argument("--no-train-metrics", action="store_true",
                   help="skip the per-update host callback with training-episode metrics")
    o.add_argument("--no-progress", action="store_true",
                   help="no tqdm bar (one line per evaluation instead)")
    o.add_argument("--compilation-cache", default=None, metavar="DIR",
                   help="JAX persistent compilation cache (later seeds / reruns skip XLA compile)")
    o.add_argument("--distributed", action="store_true",
                   help="call jax.distributed.initialize() first (multi-host)")
    return p


def flag_overrides(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    """``{scope: {field: value}}`` from the config flags given, then ``--set`` on top."""
    ppo = {field: getattr(args, field) for _, field, _ in PPO_FLAGS
           if getattr(args, field) is not None}
    if args.hidden:
        ppo["policy_hidden"] = ppo["value_hidden"] = tuple(args.hidden)
    reward = {field: getattr(args, field) for _, field, _ in REWARD_FLAGS
              if getattr(args, field) is not None}
    for flag in ("potential", "tau_mode", "r_base", "clip_dtype", "clip_attention"):
        if getattr(args, flag) is not None:
            reward[flag] = getattr(args, flag)
    if args.no_shadows:
        reward["shadows"] = False
    if args.baseline_prompt:
        reward["baseline_prompts"] = tuple(args.baseline_prompt)
    task = {} if args.episode_length is None else {"episode_length": args.episode_length}
    out = {"ppo": ppo, "reward": reward, "task": task}
    for scope, values in parse_overrides(args.set).items():
        out[scope].update(values)
    return out
