"""Training: ``train(ExperimentConfig, callbacks) -> TrainResult``.

Physics, rendering, CLIP and shaping run inside Brax's compiled training epoch; between epochs
the host evaluates the policy on the *unshaped* env (the task's own reward and success, as
ManiSkill reports them) and hands every row to the callbacks. See docs/training.md. The command
line ``python -m rzjax.train`` is ``rzjax.train_cli``, a script on top of this library.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

from rzjax.experiment import Callback, ExperimentConfig, RunInfo, TrainResult
from rzjax.run_folder import ResumePoint

__all__ = ["NonFiniteTrainingError", "ResumePoint", "train"]

# Brax's episode logger repeats the loss metrics; rows keep them under training/ only.
_LOSS_KEYS = {"total_loss", "policy_loss", "v_loss", "entropy_loss", "kl_mean", "learning_rate"}


class NonFiniteTrainingError(FloatingPointError):
    """PPO produced a non-finite loss or parameters; the run stops before saving them."""


def _check_finite(tree: Any, what: str, step: int) -> None:
    import jax
    import numpy as np

    for leaf in jax.tree_util.tree_leaves(tree):
        if not np.all(np.isfinite(np.asarray(leaf))):
            raise NonFiniteTrainingError(
                f"non-finite {what} at step {step}: training stopped before saving them "
                "(check the reward weights and scales; the last checkpoint is the last good one)")


class _EvalSchedule:
    """Brax's two host callbacks, turned into one metrics row per epoch and its checkpoint.

    With ``run_evals=False``, Brax 0.14.2's ``ppo.train`` calls ``policy_params_fn(step, ...)``
    at step 0 and after every epoch, each time *before* ``progress_fn(step, metrics)`` with that
    epoch's training metrics (none at step 0); the training-episode metrics (``episode/...``)
    reach ``progress_fn`` while the epoch runs. ``tests/test_train_callbacks.py`` pins this
    order. So ``evaluate`` (from ``policy_params_fn``) evaluates the new parameters first, and
    ``end_epoch`` (from ``progress_fn``) writes the row with that evaluation and the epoch's
    training-episode metrics, then hands the parameters to ``on_params``.
    """

    def __init__(self, run: RunInfo, callbacks: Sequence[Callback]):
        import jax

        from rzjax.evaluate import EPOCH_EVAL_KEY_OFFSET

        self.run, self.callbacks = run, callbacks
        self.offset, self.fresh = run.start_step, run.restore is None
        self.eval_key = jax.random.PRNGKey(EPOCH_EVAL_KEY_OFFSET + run.config.seed)
        self.rows: list[dict[str, float]] = []
        self.t0 = time.time()
        self._evaluator = None
        self._eval: dict[str, Any] = {}  # eval/ metrics of the newest parameters
        self._episodes: dict[str, Any] = {}  # the newest training-episode metrics
        self._pending: tuple[int, Any] | None = None  # (step, params) saved after their row
        self.last_step: int | None = None  # the newest env step Brax reported

    def policy_params_fn(self, step: int, make_policy, params) -> None:
        """Brax's ``policy_params_fn``: ``evaluate``."""
        self.evaluate(step, make_policy, params)

    def progress_fn(self, step: int, metrics: dict) -> None:
        """Brax's ``progress_fn``: ``record_episodes`` during an epoch, else ``end_epoch``."""
        if any(k.startswith("episode/") for k in metrics):
            self.record_episodes(metrics)
        else:
            self.end_epoch(step, metrics)

    def evaluate(self, step: int, make_policy, params) -> None:
        """Check and queue the new parameters, evaluate them; the initial row at step 0."""
        from rzjax.evaluate import make_evaluator, summarize

        self.last_step = self.offset + step
        run = self.run
        if not run.config.evaluate:
            if step > 0:
                _check_finite(params, "policy/value parameters", self.offset + step)
                self._pending = (self.offset + step, params)
            return
        if self._evaluator is None:
            self._evaluator = make_evaluator(run.env, make_policy, run.config.ppo.num_eval_envs,
                                             run.episode_length)
        if step > 0:
            _check_finite(params, "policy/value parameters", self.offset + step)
            self._pending = (self.offset + step, params)  # saved once its row is logged
        stats = summarize(self._evaluator(params, self.eval_key))
        self._eval = {f"eval/{k}": v for k, v in stats.items()}
        if step == 0 and self.fresh:
            self._emit(0, self._eval)

    def record_episodes(self, metrics: dict) -> None:
        """Keep the newest value of each training-episode metric (Brax's loss keys are logged
        once, below)."""
        # Brax logs a window's episode metrics only if an episode ended in it; envs that reset
        # together end their episodes in the same few windows, and the others carry only
        # episode/sps: a key keeps its last value until episodes end again.
        self._episodes = {**self._episodes, **{k: v for k, v in metrics.items()
                                               if k.split("/", 1)[1] not in _LOSS_KEYS
                                               and not k.startswith("episode/policy_dist")}}

    def end_epoch(self, step: int, metrics: dict) -> None:
        """The epoch's row (evaluation + episodes + losses), then its parameters' checkpoint."""
        for k in ("training/total_loss", "training/policy_loss", "training/v_loss"):
            if k in metrics and not math.isfinite(float(metrics[k])):
                raise NonFiniteTrainingError(
                    f"non-finite {k} = {float(metrics[k])} at step {self.offset + step}: "
                    "training stopped (check the reward weights and scales)")
        self._emit(self.offset + step, {**self._eval, **self._episodes, **metrics,
                                        "env_steps_per_s": metrics.get("training/sps",
                                                                       float("nan"))})
        # A checkpoint is written only after its metrics row, so a run cut in between
        # resumes from an older checkpoint and drops the newer rows: no row is ever missing.
        if self._pending is not None:
            pstep, params = self._pending
            self._pending = None
            for cb in self.callbacks:
                cb.on_params(pstep, params)

    def _emit(self, step: int, metrics: dict) -> None:
        row = {"step": float(step), "wall_s": time.time() - self.t0}
        for k, v in metrics.items():
            try:
                row[k] = float(v)
            except (TypeError, ValueError):
                continue
        self.rows.append(row)
        for cb in self.callbacks:
            cb.on_eval(row)


def _reference(config: ExperimentConfig, env: Any) -> tuple[Any, Any] | None:
    """The stored start and goal states a relative tau measures a CLIP potential's span on."""
    rc = config.reward
    if rc.tau_mode != "relative" or rc.tau_span is not None or not rc.uses_clip:
        return None
    from rzjax.completion import episodes

    try:
        return episodes.reference_states(config.task, env)
    except (episodes.MissingEpisodesError, episodes.StaleEpisodesError) as e:
        raise ValueError(
            f"tau_mode='relative' needs the potential's rise from start to goal, and task "
            f"{config.task!r} has no usable stored reference episodes ({e}); set "
            "RewardZeroConfig.tau_span (reward.tau_span; docs/reward.md, 'When does the "
            "completion bonus fire?')") from None


def train(config: ExperimentConfig, callbacks: Sequence[Callback] = (), *, env: Any = None,
          clip_model: Any = None, restore: ResumePoint | None = None) -> TrainResult:
    """Train PPO as ``config`` says; ``callbacks`` see every evaluation row and the result.

    ``env`` and ``clip_model`` (a ``LoadedCLIP``) replace the ones the config names (e.g. to
    share one loaded CLIP across seeds); ``restore``, a ``ResumePoint`` (what
    ``rzjax.run_folder.prepare`` returns, or ``ResumePoint(checkpoint_path, its_step)``),
    resumes from that checkpoint. Non-finite losses or parameters raise
    ``NonFiniteTrainingError`` before ``on_params``.
    """
    import jax

    from rzjax import brax_compat, quiet_imports, rollout, tasks

    with quiet_imports.quiet():  # mujoco.mjx's import notices (via brax)
        from brax.training.agents.ppo import train as ppo_train
    from rzjax.clip.config import has_random_weights
    from rzjax.evaluate import FINAL_EVAL_KEY_OFFSET, make_evaluator, summarize
    from rzjax.reward.config import describe

    if restore is not None and not isinstance(restore, ResumePoint):
        raise TypeError(f"restore={restore!r}: expected a ResumePoint(checkpoint, step) "
                        "(rzjax.train.ResumePoint) or None")
    start = restore or ResumePoint()
    brax_compat.install()
    if jax.process_index() > 0:  # multi-host: process 0 alone evaluates, logs and checkpoints
        callbacks = ()
        config = config.replace(evaluate=False)
    env = env if env is not None else tasks.make(config.task, **dict(config.task_overrides))
    ppo = config.ppo
    devices = min(config.max_devices or jax.local_device_count(), jax.local_device_count())
    ppo.validate(devices * jax.process_count())
    episode_length = rollout.episode_length(env)
    reward_kwargs = {}
    label, built, random_weights = describe(None), None, False
    if config.reward is not None:
        from rzjax.reward import RewardZero

        if config.uses_clip and clip_model is None:
            from rzjax import clip as rzclip

            clip_model = rzclip.load(config.clip)
        rz = RewardZero.create(env, goal=config.goal or None, clip=clip_model,
                               config=config.reward, reference=_reference(config, env))
        label, built = rz.model_name, rz.config
        random_weights = has_random_weights(rz.embedder)
        # Shaped training env; Brax's eval env (unused: run_evals=False) stays unshaped.
        reward_kwargs = rz.ppo_kwargs(env)
    remaining = max(ppo.num_timesteps - start.step, 0)
    run = RunInfo(config=config, env=env, reward_model=label,
                  network_factory=ppo.network_factory(), episode_length=episode_length,
                  start_step=start.step, restore=start.checkpoint,
                  end_step=ppo.trained_steps(start.step), reward_config=built,
                  random_weights=random_weights)
    for cb in callbacks:
        cb.on_start(run)

    schedule = _EvalSchedule(run, callbacks)
    make_policy, params, _ = ppo_train.train(
        env, **{**ppo.brax_kwargs(), "num_timesteps": remaining},
        episode_length=episode_length, **reward_kwargs, network_factory=run.network_factory,
        seed=config.seed, run_evals=False, num_eval_envs=ppo.num_eval_envs,
        log_training_metrics=config.train_metrics, training_metrics_steps=ppo.env_steps_per_update,
        restore_checkpoint_path=start.checkpoint, progress_fn=schedule.progress_fn,
        policy_params_fn=schedule.policy_params_fn, max_devices_per_host=devices)
    wall = time.time() - schedule.t0
    final: dict[str, float] = {}
    if config.evaluate:
        final_eval = make_evaluator(env, make_policy, config.final_eval_envs, episode_length)
        final_key = jax.random.PRNGKey(FINAL_EVAL_KEY_OFFSET + config.seed)
        final = summarize(final_eval(params, final_key))
    # the steps Brax trained (whole epochs: num_timesteps rounded up), as it reported them
    trained = schedule.last_step if schedule.last_step is not None else run.end_step
    final.update(wall_s=wall, steps=float(trained), eval_envs=config.final_eval_envs)
    result = TrainResult(make_policy, params, schedule.rows, final)
    for cb in callbacks:
        cb.on_end(result)
    return result
