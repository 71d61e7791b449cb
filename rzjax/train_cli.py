"""``python -m rzjax.train`` (console script ``rzjax-train``): flags -> frozen configs -> ``train``.

A script on top of the library: it parses the flags, builds one ``ExperimentConfig`` per run,
prepares the run folders and calls ``rzjax.train.train`` with the callbacks of
``rzjax.callbacks``. Every default lives in a config dataclass (``PPOConfig`` via the task's
tuned settings, ``RewardZeroConfig``, ``ExperimentConfig``): a config flag defaults to "not
given", and ``--help`` prints the dataclass value (the flags: ``rzjax.train_flags``).
``--set SCOPE.FIELD=VALUE`` reaches every field (``rzjax.overrides``), ``--config RUN_DIR``
starts from a recorded run. User errors end in one line (``rzjax.cli``).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import textwrap
from typing import Any

from rzjax import validate
from rzjax.caches import configure_compilation_cache
from rzjax.cli import one_line, run_main
from rzjax.errors import UserError
from rzjax.experiment import ExperimentConfig
from rzjax.run_folder import OptionNames
from rzjax.train_flags import PROG, build_parser, finite_float, flag_overrides

__all__ = ["PROG", "LastCheckpoint", "build_parser", "experiment_configs", "finite_float", "main",
           "run_dir", "settings_lines", "weights_message"]

# How run-folder messages name their fixes here (the library speaks Python: overwrite=True).
FLAG_NAMES = OptionNames(out="--out", resume="--resume", overwrite="--overwrite")
CPU_ENVS = 128  # more envs on a CPU: a note (a CPU gets no faster per env step)
CPU_VIDEO_SIDE = 64  # larger MJX-task videos on a CPU: a note (~1 s a frame at 224 px)
COMPARED = ("dense", "dense+zero")  # the reward modes --compare runs


def experiment_configs(args: argparse.Namespace) -> list[ExperimentConfig]:
    """One ``ExperimentConfig`` per (reward mode, seed): ``--config``'s run (else the task's
    defaults), the flags given and ``--set`` applied; bad values raise ValueError."""
    from rzjax.reward.config import RewardZeroConfig, config_for_mode
    from rzjax.run_config import apply_overrides, experiment_from_metadata, read_metadata

    if args.config:
        base = experiment_from_metadata(read_metadata(args.config))
        if args.task is not None and args.task != base.task:
            raise ValueError(f"--task {args.task} differs from the task of --config "
                             f"{args.config} ({base.task}); drop one of them")
        mode = base.reward_mode
    else:
        base, mode = ExperimentConfig(task=args.task or ExperimentConfig.task), None
    # This command trains Reward-Zero unless told otherwise (--help says why it differs from
    # the API's dense default): the mode of RewardZeroConfig, whose defaults the flags edit.
    mode = args.reward or mode or RewardZeroConfig.mode
    base = base.replace(reward=base.reward or RewardZeroConfig())
    base = apply_overrides(base, flag_overrides(args))
    changes: dict[str, Any] = {}
    if args.no_train_metrics:
        changes["train_metrics"] = False
    if args.clip is not None:
        changes["clip"] = args.clip
    if args.goal is not None:
        if any(not g.strip() for g in args.goal):
            raise ValueError("--goal must be a non-empty sentence")
        changes["goal"] = tuple(args.goal)
    if args.final_eval_envs is not None:
        changes["final_eval_envs"] = args.final_eval_envs
    base = base.replace(**changes)
    if base.ppo.num_timesteps < 1:
        raise ValueError(f"--steps must be >= 1, got {base.ppo.num_timesteps}")
    seeds = args.seeds or [base.seed]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds {' '.join(map(str, seeds))} repeats a seed; "
                         "each seed is one run folder")
    modes = COMPARED if args.compare else (mode,)
    return [base.replace(seed=seed, reward=config_for_mode(m, base.reward))
            for m in modes for seed in seeds]


def run_dir(out: str, config: ExperimentConfig) -> str:
    """The run folder of ``config`` under ``out``."""
    return os.path.join(out, f"{config.task}_{config.reward_mode.replace('+', '_')}"
                             f"_seed{config.seed}")


def settings_lines(config: ExperimentConfig) -> list[str]:
    """The resolved task, PPO and Reward-Zero settings of a run, one wrapped block each."""
    from rzjax.run_config import task_settings

    blocks = [("task", task_settings(config)), ("ppo", dataclasses.asdict(config.ppo))]
    if config.reward is not None:
        blocks.append(("reward", dataclasses.asdict(config.reward)))
    return [textwrap.fill(", ".join(f"{k}={v}" for k, v in values.items()), width=100,
                          initial_indent=f"{name}: ", subsequent_indent="    ")
            for name, values in blocks]


def weights_message(e) -> str:
    """A ``WeightsUnavailableError`` in three lines that name this command's flags only."""
    from rzjax.clip.conversion import hub_offline

    skip = "" if hub_offline() else "; HF_HUB_OFFLINE=1 skips the hub"
    return (f"error: CLIP {e.model} weights are not in the cache and cannot be downloaded "
            f"({e.reason}{skip})\n"
            "  without them: --clip tiny-random (RANDOM WEIGHTS: checks the pipeline, learns "
            "nothing) or --potential oracle (ground-truth progress, no CLIP)\n"
            f"  with them: convert them where the hub can be reached (docs/clip.md, "
            f"\"Offline machines\") and copy the folder to {e.target}")


class LastCheckpoint:
    """What Ctrl-C reports: the newest checkpoint of the run in progress (``checkpointer``)."""

    def __init__(self):
        self.checkpointer = None  # the Checkpointer of the run training now

    def __call__(self) -> str:
        ck = self.checkpointer
        if ck is None or ck.last is None:
            return "no checkpoint was written by this run"
        return f"last checkpoint {ck.last} (continue with --resume)"


def main(argv: list[str] | None = None) -> int:
    """Parse flags, train every requested run; the exit code (2: bad flags or missing CLIP
    weights, 1: another user error, in one line; ``--debug``: traceback). Ctrl-C ends in one
    line naming the last checkpoint."""
    last = LastCheckpoint()
    return run_main(lambda a: _run(a, last), argv, on_interrupt=last)


def _run(argv, last: LastCheckpoint) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        configs = _checked_configs(args)
    except (ValueError, UserError) as e:
        parser.error(one_line(e))
    from rzjax import clip as rzclip

    clip = None
    if any(c.uses_clip for c in configs):
        try:
            clip = rzclip.load(configs[0].clip)
        except rzclip.WeightsUnavailableError as e:
            print(weights_message(e), file=sys.stderr)
            return 2
    return _train_all(args, configs, clip, last)


def _checked_configs(args) -> list[ExperimentConfig]:
    """The run configs, every flag and folder checked and JAX started, before anything is
    built; ValueError or UserError for bad usage."""
    for flag, value, low in (("--video-every", args.video_every, 0),
                             ("--video-episodes", args.video_episodes, 1),
                             ("--video-size", args.video_size, 8)):
        if value is not None and value < low:
            raise ValueError(f"{flag} {value} must be >= {low}")
    configs = experiment_configs(args)
    for flag, folder in (("--out", args.out), ("--compilation-cache", args.compilation_cache)):
        if folder:
            validate.writable_folder(folder, flag)
    import jax

    if args.distributed:
        jax.distributed.initialize()
    configure_compilation_cache(args.compilation_cache)
    for c in configs:
        c.ppo.validate(jax.device_count())
    return configs


def _train_all(args, configs: list[ExperimentConfig], clip, last: LastCheckpoint) -> int:
    import jax

    from rzjax import clip as rzclip
    from rzjax import tasks
    from rzjax import train as tr
    from rzjax.reward.config import REWARD_MODES, describe
    from rzjax.tasks.base import MjxTask

    first = configs[0]
    out = args.out or f"runs/{first.task}"
    clip_label = None if clip is None else rzclip.describe(clip.config)
    labels = {describe(c.reward, clip_label) for c in configs if c.reward is not None}
    modes_run = sorted({c.reward_mode for c in configs}, key=REWARD_MODES.index)
    seeds = sorted({c.seed for c in configs})
    print(f"rzjax.train task={first.task} reward={'/'.join(modes_run)} "
          f"reward_model={'/'.join(sorted(labels)) or describe(None)} seeds={seeds} "
          f"devices={jax.device_count()}")
    for line in settings_lines(configs[-1]):
        print(line)
    ppo = first.ppo
    env = tasks.make(first.task, **dict(first.task_overrides))
    # MJX physics and rendering are slow on a CPU; the toy (not an MjxTask) is quick
    mjx_on_cpu = jax.default_backend() == "cpu" and isinstance(env, MjxTask)
    if mjx_on_cpu and ppo.num_envs > CPU_ENVS:
        print(f"note: training {first.task} with {ppo.num_envs} envs on a CPU: MJX on a CPU "
              f"gets no faster per env step with more envs; use a GPU, or try --num-envs 8 "
              f"--steps 512 (docs/training.md, Training without a GPU)", file=sys.stderr)
    starts = _prepare_folders(args, out, configs, env, clip_label)
    print(f"watch it: tensorboard --logdir {out}")
    video_size = _video_size(args, configs, clip, mjx_on_cpu)
    lead = jax.process_index() == 0
    results: dict[str, list] = {m: [] for m in modes_run}
    for config, (folder, start) in zip(configs, starts, strict=True):
        callbacks = _callbacks(args, config, folder, start, video_size, last)
        res = tr.train(config, callbacks, env=env, clip_model=clip, restore=start)
        results[config.reward_mode].append(res)
        trained = int(res.metrics[-1]["step"]) if res.metrics else start.step
        if trained != config.ppo.num_timesteps:  # the step Brax itself reported last
            p = config.ppo
            print(f"note: trained {trained:,} env steps for --steps {p.num_timesteps:,}: Brax "
                  f"rounds each of the {p.num_evals - 1} epochs up to whole PPO updates of "
                  f"{p.env_steps_per_update:,} env steps")
        if not args.no_video and lead:
            print(f"videos: {os.path.join(os.path.abspath(folder), 'videos')}")
    if len(configs) > 1 and lead:
        _compare(out, first.task, modes_run, labels, results)
    return 0


def _prepare_folders(args, out: str, configs: list[ExperimentConfig], env, clip_label):
    """(run folder, ``ResumePoint``) of every run, each folder checked before any trains."""
    import jax

    from rzjax import callbacks as cbs
    from rzjax import run_folder
    from rzjax.reward.config import describe

    starts = []
    lead = jax.process_index() == 0  # multi-host: process 0 alone owns the run folders
    for config in configs:
        folder = run_dir(out, config)
        meta = cbs.run_metadata(config, env, describe(config.reward, clip_label))
        if lead:
            start = run_folder.prepare(folder, meta, resume=args.resume,
                                       overwrite=args.overwrite, names=FLAG_NAMES)
        else:  # read-only: the same checkpoint process 0 resumes from (a shared --out)
            ckpt = run_folder.newest_good_checkpoint(os.path.join(folder, "checkpoints"),
                                                     log=lambda m: None) if args.resume \
                else (None, 0)
            start = run_folder.ResumePoint(*ckpt)
        starts.append((folder, start))
    for note in dict.fromkeys(c.ppo.rounding_note(s.step) for c, (_, s) in zip(configs, starts,
                                                                                 strict=True)):
        if note:  # e.g. --steps 40 with 3 evaluations of 40-step epochs: 80 steps
            print(f"note: {note}", file=sys.stderr)
    for folder, _ in starts:
        print(f"run folder: {os.path.abspath(folder)}")
    return starts


def _video_size(args, configs: list[ExperimentConfig], clip, mjx_on_cpu: bool) -> int | None:
    """``--video-size``, else the frame size CLIP sees; a note when filming is slow here."""
    from rzjax.videos import frame_settings

    first, size = configs[0], args.video_size
    clip_run = next((c for c in configs if c.uses_clip), None)
    if size is None and clip is not None and clip_run is not None:  # what CLIP sees
        size = clip_run.reward.resolution or clip.config.image_size
    side = frame_settings(first.reward, size)[0]
    if mjx_on_cpu and not args.no_video and side > CPU_VIDEO_SIDE:
        print(f"note: the end-of-run video renders {args.video_episodes} episodes at {side} px: "
              f"minutes on a CPU (docs/training.md); --video-size 64 or --no-video for less",
              file=sys.stderr)
    return size


def _callbacks(args, config: ExperimentConfig, folder: str, start, video_size,
               last: LastCheckpoint) -> list:
    """The callbacks of one run: its folder, checkpoints, compile time, videos, W&B, progress."""
    from tqdm import tqdm

    from rzjax import callbacks as cbs
    from rzjax.video_callback import VideoRecorder

    ckpt = cbs.Checkpointer(os.path.join(folder, "checkpoints"))
    last.checkpointer = ckpt
    callbacks = [cbs.RunFolder(folder, start), ckpt, cbs.CompileTime(log=tqdm.write)]
    if not args.no_video:
        callbacks.append(VideoRecorder(folder, every=args.video_every,
                                       episodes=args.video_episodes, size=video_size,
                                       seed=config.seed))
    if args.wandb:
        from rzjax.wandb_logger import WandbLogger

        callbacks.append(WandbLogger(project=args.wandb_project, mode=args.wandb_mode,
                                     run_dir=folder))
    callbacks.append(cbs.EvalLines() if args.no_progress else cbs.ProgressBar())
    return callbacks


def _compare(out: str, task: str, modes_run, labels, results) -> None:
    from rzjax import atomic, plots
    from rzjax.reward.config import describe

    seeds = len(results[modes_run[0]])
    title = (f"{task}: {' vs '.join(modes_run)} ({seeds} seeds; "
             f"{'/'.join(sorted(labels)) or describe(None)})")
    path = plots.plot_compare({m: [r.metrics for r in rs] for m, rs in results.items()},
                              os.path.join(out, "compare.png"), title)
    summary = {m: [r.final_eval for r in rs] for m, rs in results.items()}
    atomic.write_json(os.path.join(out, "compare_summary.json"), summary)
    print(f"comparison plot: {path}")


if __name__ == "__main__":
    sys.exit(main())
