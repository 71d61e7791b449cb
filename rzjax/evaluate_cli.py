"""``python -m rzjax.evaluate RUN_DIR``: evaluate and film a trained run's checkpoint.

Loads the newest (or ``--step``'s) checkpoint with ``rzjax.load_policy``, evaluates it over
``--eval-envs`` episodes as training does (success_once, success_at_end, return, each with its
std), writes ``<out>/step<step>.json`` and a video of ``--video-episodes`` episodes
(``<out>/step<step>.mp4``, the renderer the reward uses); ``<out>`` defaults to
``RUN_DIR/eval``. User errors end in one line (``rzjax.cli``).
"""

from __future__ import annotations

import argparse
import os
import sys

from rzjax.cli import OneLineParser, run_main

PROG = "python -m rzjax.evaluate"


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return value


def build_parser() -> OneLineParser:
    """The argument parser."""
    from rzjax.video_callback import VIDEO_DEFAULTS
    from rzjax.videos import DEFAULT_SIZE

    p = OneLineParser(prog=PROG, description="Evaluate a trained run's checkpoint over N "
                      "episodes and film a few of them.")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run folder of python -m rzjax.train")
    p.add_argument("--step", type=_count, default=None,
                   help="the checkpoint's env step (default: the newest loadable one)")
    a = p.add_argument("--eval-envs", type=_count, default=None,
                       help="evaluation episodes (one env each, full episode length)")
    a.default_text = "the run's final evaluation count (final_eval_envs)"
    a = p.add_argument("--seed", type=int, default=None,
                       help="evaluation seed: episodes from PRNGKey(20000 + seed)")
    a.default_text = "the run's seed (the episodes of its final evaluation)"
    p.add_argument("--video-episodes", type=_count, default=VIDEO_DEFAULTS["episodes"],
                   help="episodes in the video, side by side (0: no video)")
    a = p.add_argument("--video-size", type=_count, default=None,
                       help="video frame side in pixels")
    a.default_text = f"the reward's resolution, else {DEFAULT_SIZE}"
    a = p.add_argument("--out", default=None, help="output folder")
    a.default_text = "RUN_DIR/eval"
    return p


def _run(argv) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.eval_envs == 0:
        parser.error("--eval-envs must be >= 1")
    if args.video_size is not None and args.video_size < 8:
        parser.error(f"--video-size {args.video_size} must be >= 8 pixels")
    if not os.path.isdir(args.run_dir):
        parser.error(f"RUN_DIR {args.run_dir} is not a folder")
    import jax

    from rzjax import atomic, videos
    from rzjax.evaluate import evaluate_policy
    from rzjax.policy import load_policy
    from rzjax.render import write_video

    loaded = load_policy(args.run_dir, args.step)
    out = os.path.abspath(args.out or os.path.join(args.run_dir, "eval"))
    os.makedirs(out, exist_ok=True)
    episodes = args.eval_envs or loaded.config.final_eval_envs
    print(f"{PROG}: {loaded.checkpoint} (step {loaded.step}, task {loaded.config.task}, "
          f"{episodes} episodes) -> {out}")
    summary = evaluate_policy(loaded, episodes, args.seed)
    record = {**summary, "step": loaded.step, "checkpoint": loaded.checkpoint,
              "task": loaded.config.task, "reward": loaded.config.reward_mode,
              "seed": loaded.config.seed if args.seed is None else args.seed}
    if args.video_episodes:
        render = videos.reward_render_fn(
            loaded.env, *videos.frame_settings(loaded.config.reward, args.video_size))
        rollout = videos.make_rollout(loaded.env, loaded.make_policy, render,
                                      args.video_episodes)
        frames = videos.video_frames(jax.device_get(
            rollout(loaded.params, jax.random.PRNGKey(record["seed"]))))
        path = write_video(frames, os.path.join(out, f"step{loaded.step:012d}.mp4"),
                           fps=videos.video_fps(loaded.env))
        record["video"] = str(path)
    json_path = os.path.join(out, f"step{loaded.step:012d}.json")
    atomic.write_json(json_path, record)
    print(f"success_once {summary['success_once']:.3f} ± {summary['success_once_std']:.3f}  "
          f"success_at_end {summary['success_at_end']:.3f} ± {summary['success_at_end_std']:.3f}"
          f"  return {summary['return']:.3f} ± {summary['return_std']:.3f}")
    print(f"wrote {json_path}" + (f" and {record['video']}" if "video" in record else ""))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Evaluate a run folder's checkpoint; the exit code (2: bad flags, 1: a user error)."""
    return run_main(_run, argv, prog=PROG)


if __name__ == "__main__":
    sys.exit(main())
