"""``python -m rzjax.train``: Brax PPO with dense, Reward-Zero or dense + Reward-Zero rewards.

Physics, rendering, CLIP and shaping run inside Brax's compiled training epoch; the host only
evaluates, logs, plots and checkpoints between epochs. See docs/training.md.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from typing import Any

from rzjax.ppo_config import PPOConfig, ppo_config
from rzjax.reward.config import RewardZeroConfig
from rzjax.train_cli import build_parser, configs_from_args

CLIP_NAMES = ("ViT-B-32", "ViT-B-16", "ViT-L-14", "tiny-random")
MODES = ("dense", "zero", "dense+zero")
_LOSS_KEYS = {"total_loss", "policy_loss", "v_loss", "entropy_loss", "kl_mean", "learning_rate"}


def make_env(task: str):
    """The Brax env of ``task`` (``point_mass`` is the toy fixture of rzjax.reward.toy)."""
    if task == "point_mass":
        from rzjax.reward.toy import PointMass

        return PointMass(physics="euler")
    from rzjax import tasks

    return tasks.make(task)


def load_reward_model(name: str):
    """(LoadedCLIP, log label); a missing real checkpoint raises ``WeightsUnavailableError``."""
    from rzjax import clip as rzclip

    if name == "tiny-random":
        loaded = rzclip.tiny_random(0)
        return loaded, rzclip.RANDOM_FIXTURE_LABEL
    loaded = rzclip.load(name)
    label = rzclip.RANDOM_FIXTURE_LABEL if loaded.config.random_fixture else name
    return loaded, label


def latest_checkpoint(ckpt_dir: str) -> tuple[str | None, int]:
    """(path, step) of the newest ``<step:012d>`` checkpoint folder, or (None, 0)."""
    if not os.path.isdir(ckpt_dir):
        return None, 0
    steps = sorted(int(d) for d in os.listdir(ckpt_dir) if d.isdigit())
    if not steps:
        return None, 0
    return os.path.join(ckpt_dir, f"{steps[-1]:012d}"), steps[-1]


def train_one(
    task: str,
    reward: str,
    ppo: PPOConfig,
    rz: RewardZeroConfig,
    clip: Any,
    seed: int,
    out_dir: str,
    *,
    label: str = "",
    goal: Any = None,
    resume: bool = False,
    final_eval_envs: int = 64,
    train_metrics: bool = True,
    show_progress: bool = True,
    env: Any = None,
) -> dict:
    """One PPO run; writes metrics.csv, TensorBoard, checkpoints, plots and final.json."""
    import functools

    import jax
    from brax.training import checkpoint as brax_ckpt
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo_train
    from tqdm import tqdm

    from rzjax import brax_compat, plots
    from rzjax.evaluate import make_evaluator, summarize
    from rzjax.logging_utils import RunLogger
    from rzjax.reward import make_wrap_env_fn

    brax_compat.install()
    if jax.process_index() > 0:  # multi-host: only process 0 logs into out_dir itself
        out_dir = os.path.join(out_dir, f"process{jax.process_index()}")
        show_progress = False
    env = env if env is not None else make_env(task)
    episode_length = int(env.episode_length) if hasattr(env, "episode_length") else 50
    ppo.validate(jax.device_count())
    wrap_fn = None
    if reward != "dense":
        rz = dataclasses.replace(rz, mode=reward)
        wrap_fn = make_wrap_env_fn(env, goal=goal, clip=clip, config=rz)
    label = label if reward != "dense" else "none (dense reward)"
    ckpt_dir = os.path.join(out_dir, "checkpoints")
    restore, offset = latest_checkpoint(ckpt_dir) if resume else (None, 0)
    remaining = max(ppo.num_timesteps - offset, 0)
    metadata = {"task": task, "reward": reward, "seed": seed, "reward_model": label,
                "ppo": dataclasses.asdict(ppo),
                "reward_zero": dataclasses.asdict(rz) if reward != "dense" else None,
                "resumed_from": restore, "devices": [str(d) for d in jax.devices()]}
    logger = RunLogger(out_dir, metadata, resume=resume)
    network_factory = functools.partial(
        ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=ppo.policy_hidden,
        value_hidden_layer_sizes=ppo.value_hidden)
    ckpt_config = brax_ckpt.network_config(
        observation_size=env.observation_size, action_size=env.action_size,
        normalize_observations=ppo.normalize_observations, network_factory=network_factory)
    eval_key = jax.random.PRNGKey(10_000 + seed)
    run_state: dict[str, Any] = {"eval": {}, "episode": {}, "evaluator": None, "last": offset}
    tag = f"{task} {reward} seed={seed} reward_model={label}"
    bar = tqdm(total=ppo.num_timesteps, initial=offset, desc=tag, disable=not show_progress,
               unit="step", unit_scale=True, file=sys.stdout)

    def policy_params_fn(step, make_policy, params):
        if run_state["evaluator"] is None:
            run_state["evaluator"] = make_evaluator(env, make_policy, ppo.num_eval_envs,
                                                    episode_length)
        stats = summarize(run_state["evaluator"](params, eval_key))
        run_state["eval"] = {f"eval/{k}": v for k, v in stats.items()}
        if step > 0:
            brax_ckpt.save(ckpt_dir, offset + step, params, ckpt_config)
        elif not restore:
            logger.log(0, run_state["eval"])

    def progress_fn(step, metrics):
        if any(k.startswith("episode/") for k in metrics):  # training-episode callback
            # Brax's episode logger repeats the loss metrics; keep them under training/ only.
            run_state["episode"] = {k: v for k, v in metrics.items()
                                    if k.split("/", 1)[1] not in _LOSS_KEYS
                                    and not k.startswith("episode/policy_dist")}
            return
        row = {**run_state["eval"], **run_state["episode"], **metrics}
        row["env_steps_per_s"] = metrics.get("training/sps", float("nan"))
        logger.log(offset + step, row)
        bar.update(offset + step - run_state["last"])
        run_state["last"] = offset + step
        bar.set_postfix(sps=f"{row['env_steps_per_s']:.0f}",
                        success=f"{row.get('eval/success_once', float('nan')):.2f}")
        bar.write(f"[{tag}] step {offset + step}: sps {row['env_steps_per_s']:.0f} "
                  f"success_once {row.get('eval/success_once', float('nan')):.3f} "
                  f"success_at_end {row.get('eval/success_at_end', float('nan')):.3f} "
                  f"return {row.get('eval/return', float('nan')):.3f}")

    t0 = time.time()
    make_policy, params, _ = ppo_train.train(
        env, **{**ppo.brax_kwargs(), "num_timesteps": remaining},
        episode_length=episode_length, wrap_env_fn=wrap_fn, network_factory=network_factory,
        seed=seed, run_evals=False, num_eval_envs=ppo.num_eval_envs,
        log_training_metrics=train_metrics, training_metrics_steps=ppo.env_steps_per_update,
        restore_checkpoint_path=restore, progress_fn=progress_fn,
        policy_params_fn=policy_params_fn)
    wall = time.time() - t0
    bar.close()
    final_eval = make_evaluator(env, make_policy, final_eval_envs, episode_length)
    final = summarize(final_eval(params, jax.random.PRNGKey(20_000 + seed)))
    final.update(wall_s=wall, steps=offset + remaining, reward_model=label, task=task,
                 reward=reward, seed=seed, eval_envs=final_eval_envs)
    with open(os.path.join(out_dir, "final.json"), "w") as f:
        json.dump(final, f, indent=2)
    plots.plot_run(logger.rows, out_dir, tag)
    logger.close()
    print(f"[{tag}] final ({final_eval_envs} eval envs): success_once "
          f"{final['success_once']:.3f} success_at_end {final['success_at_end']:.3f} "
          f"return {final['return']:.3f}  ({wall:.0f} s)")
    return {"rows": logger.rows, "final": final, "out_dir": out_dir}


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit code (2 = bad flags or missing CLIP weights)."""
    parser = build_parser(CLIP_NAMES, MODES)
    args = parser.parse_args(argv)
    try:
        ppo, rz = configs_from_args(args, ppo_config)
        import jax

        if args.distributed:
            jax.distributed.initialize()
        if args.compilation_cache:
            jax.config.update("jax_compilation_cache_dir", args.compilation_cache)
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)

        ppo.validate(jax.device_count())
    except ValueError as e:
        parser.error(str(e))
    modes = ["dense", "dense+zero"] if args.compare else [args.reward]
    clip, label = None, ""
    if any(m != "dense" for m in modes) and rz.uses_clip:
        from rzjax.clip import WeightsUnavailableError

        try:
            clip, label = load_reward_model(args.clip)
        except WeightsUnavailableError as e:
            print(f"error: CLIP weights for {args.clip} are not available.\n{e}", file=sys.stderr)
            return 2
    elif rz.potential == "oracle":
        label = "oracle progress (ground truth, not CLIP)"
    print(f"rzjax.train task={args.task} reward={'/'.join(modes)} reward_model={label or 'none'}"
          f" seeds={args.seeds} devices={jax.device_count()}")
    results: dict[str, list] = {m: [] for m in modes}
    for mode in modes:
        for seed in args.seeds:
            run_dir = os.path.join(args.out, f"{args.task}_{mode.replace('+', '_')}_seed{seed}")
            res = train_one(args.task, mode, ppo, rz, clip, seed, run_dir, label=label,
                            goal=args.goal or None, resume=args.resume,
                            final_eval_envs=args.eval_envs,
                            train_metrics=not args.no_train_metrics,
                            show_progress=not args.no_progress)
            results[mode].append(res)
    if len(modes) > 1 or len(args.seeds) > 1:
        from rzjax import plots

        title = f"{args.task}: {' vs '.join(modes)} ({len(args.seeds)} seeds; {label})"
        path = plots.plot_compare({m: [r["rows"] for r in rs] for m, rs in results.items()},
                                  os.path.join(args.out, "compare.png"), title)
        summary = {m: [r["final"] for r in rs] for m, rs in results.items()}
        with open(os.path.join(args.out, "compare_summary.json"), "w") as f:
            json.dump(summary, f, indent=2)
        print(f"comparison plot: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
