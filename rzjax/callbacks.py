"""The callbacks ``python -m rzjax.train`` attaches to ``train``: run folder, checkpoints, bar.

``RunFolder`` writes metadata.json, metrics.csv, TensorBoard, final.json and the plots of one
run; ``Checkpointer`` saves Brax checkpoints (``<step:012d>`` folders, each renamed into place
when whole, readable by Brax's PPO ``load_policy`` too); ``ProgressBar`` shows a tqdm bar with
the latest success rate, ``EvalLines`` one line per evaluation without a bar, ``CompileTime`` how
long the first epoch spent tracing and compiling; ``VideoRecorder`` (``rzjax.video_callback``)
films the policy. Each works alone, so a notebook can pick any of them. metadata.json and
final.json record ``trained_steps`` / ``steps``: the env steps Brax really trained,
``num_timesteps`` rounded up to whole epochs.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from typing import Any

from rzjax import atomic
from rzjax.experiment import Callback, ExperimentConfig, RunInfo, TrainResult
from rzjax.run_folder import ResumePoint

__all__ = ["Checkpointer", "CompileTime", "EvalLines", "ProgressBar", "RunFolder",
           "eval_line", "final_line", "potential_text", "run_metadata", "threshold_text"]

# jax.monitoring events of tracing, lowering and XLA compilation (jax._src.dispatch).
COMPILE_EVENTS = ("/jax/core/compile/jaxpr_trace_duration",
                  "/jax/core/compile/jaxpr_to_mlir_module_duration",
                  "/jax/core/compile/backend_compile_duration")


def run_metadata(cfg: ExperimentConfig, env: Any, reward_model: str) -> dict[str, Any]:
    """The JSON-able description of a run (config, goal sentences, code version, devices)."""
    import jax

    from rzjax.run_folder import code_version

    return {"task": cfg.task, "reward": cfg.reward_mode, "seed": cfg.seed,
            "reward_model": reward_model, "ppo": dataclasses.asdict(cfg.ppo),
            "reward_zero": dataclasses.asdict(cfg.reward) if cfg.reward is not None else None,
            "task_overrides": dict(cfg.task_overrides), "clip": cfg.clip,
            "final_eval_envs": cfg.final_eval_envs,
            "goal": list(cfg.goal) or [getattr(env, "goal", "")],
            "code_version": code_version(), "devices": [str(d) for d in jax.devices()]}


def threshold_text(rc: Any) -> str:
    """One line saying where the completion bonus sigma(k (Phi_hat - tau)) is read."""
    if rc.tau_mode == "absolute":
        return f"sigma({rc.k:g} (Phi - {rc.tau:g})) (tau_mode=absolute)"
    return (f"sigma({rc.k:g} ((Phi - Phi(s0)) / {rc.tau_span:.4g} - {rc.tau:g})) "
            f"(tau_mode=relative, tau_span={rc.tau_span:.4g})")


def potential_text(row: dict[str, float]) -> str:
    """`` phi mean [min, max] sigma mean`` of a row's training episodes ('' without them)."""
    keys = ("episode/potential/mean", "episode/potential/min", "episode/potential/max",
            "episode/activation/mean")
    if not all(k in row for k in keys):
        return ""
    mean, lo, hi, act = (row[k] for k in keys)
    return f" phi {mean:.3f} [{lo:.3f}, {hi:.3f}] sigma {act:.3f}"


class RunFolder(Callback):
    """metadata.json, metrics.csv + TensorBoard (every row), final.json and plots at the end.

    ``start`` is the ``rzjax.run_folder.prepare`` result: a resumed run keeps its recorded
    metadata (plus a ``resumes`` entry) and its metrics rows up to the checkpoint.
    """

    def __init__(self, out_dir: str, start: ResumePoint | None = None):
        self.out_dir = os.path.abspath(out_dir)
        self.start = start or ResumePoint()
        self.logger = None
        self.metadata: dict[str, Any] = {}
        self.requested = 0
        self.tag = ""

    def on_start(self, run: RunInfo) -> None:
        """Write metadata.json (atomically) and open the logger with the kept rows."""
        from rzjax.metrics_log import RunLogger

        self.tag = run.tag
        meta = {**run_metadata(run.config, run.env, run.reward_model), "resumed_from": None,
                "trained_steps": run.end_step}
        if run.reward_config is not None:  # the span a relative tau used (measured or set)
            meta["tau_span"] = run.reward_config.tau_span
        if self.start.metadata is not None:  # resumed: the recorded config stays the record
            resumes = list(self.start.metadata.get("resumes", []))
            resumes.append({"from": self.start.checkpoint, "step": self.start.step,
                            "num_timesteps": meta["ppo"]["num_timesteps"],
                            "trained_steps": run.end_step,
                            "code_version": meta["code_version"], "date": time.strftime("%F %T")})
            meta = {**self.start.metadata, "resumes": resumes,
                    "resumed_from": self.start.checkpoint, "trained_steps": run.end_step}
        self.metadata = meta
        self.requested = run.config.ppo.num_timesteps  # this run's ask (a resume may change it)
        os.makedirs(self.out_dir, exist_ok=True)
        atomic.write_json(os.path.join(self.out_dir, "metadata.json"), meta)
        header = (f"task={meta['task']} reward={meta['reward']} seed={meta['seed']} "
                  f"reward_model={meta['reward_model']}")
        self.logger = RunLogger(self.out_dir, header, self.start.rows)

    def on_eval(self, row: dict[str, float]) -> None:
        """Append the row to metrics.csv and TensorBoard."""
        self.logger.log(int(row["step"]), {k: v for k, v in row.items() if k != "step"})

    def on_end(self, result: TrainResult) -> None:
        """Write final.json and the run's plots; close TensorBoard; release the folder."""
        from rzjax import plots

        meta = self.metadata
        trained = int(result.final_eval.get("steps", meta.get("trained_steps") or 0))
        if trained != meta.get("trained_steps"):  # the record states what happened
            self.metadata = meta = {**meta, "trained_steps": trained}
            atomic.write_json(os.path.join(self.out_dir, "metadata.json"), meta)
        final = {**result.final_eval, "reward_model": meta["reward_model"], "task": meta["task"],
                 "reward": meta["reward"], "seed": meta["seed"],
                 "num_timesteps": self.requested}
        atomic.write_json(os.path.join(self.out_dir, "final.json"), final)
        plots.plot_run(self.logger.rows, self.out_dir, self.tag)
        self.logger.close()
        if self.start.claim is not None:
            self.start.claim.release()


class Checkpointer(Callback):
    """Brax checkpoints (params + network config) under ``ckpt_dir/<step:012d>``."""

    def __init__(self, ckpt_dir: str):
        self.ckpt_dir = os.path.abspath(ckpt_dir)  # orbax refuses relative paths
        self._config = None
        self.last: str | None = None  # the newest checkpoint written by this run

    def on_start(self, run: RunInfo) -> None:
        """Build the network config stored beside every checkpoint."""
        from rzjax import quiet_imports

        with quiet_imports.quiet():  # mujoco.mjx's import notices (via brax)
            from brax.training import checkpoint as brax_ckpt

        self._config = brax_ckpt.network_config(
            observation_size=run.env.observation_size, action_size=run.env.action_size,
            normalize_observations=run.config.ppo.normalize_observations,
            network_factory=run.network_factory)

    def on_params(self, step: int, params: Any) -> None:
        """Save the parameters of ``step`` (whole or not at all; readable by Brax's PPO
        ``load_policy``; a failure says what is kept)."""
        from rzjax.run_folder import CheckpointWriteError, save_checkpoint

        try:
            self.last = save_checkpoint(self.ckpt_dir, step, params, self._config)
        except CheckpointWriteError as e:
            kept = f"the newest checkpoint is {self.last}" if self.last else \
                "no checkpoint of this run was written"
            raise CheckpointWriteError(f"{e}; the metrics rows up to step {step} are on disk and "
                                       f"{kept}: free space, then resume the run") from e


def eval_line(tag: str, row: dict[str, float]) -> str:
    """One evaluation row as a log line: step, env steps/s, the three success metrics and,
    with Reward-Zero, its training episodes' Phi and sigma (``potential_text``)."""
    nan = float("nan")
    return (f"[{tag}] step {int(row['step'])}: sps {row.get('env_steps_per_s', nan):.0f} "
            f"success_once {row.get('eval/success_once', nan):.3f} "
            f"success_at_end {row.get('eval/success_at_end', nan):.3f} "
            f"return {row.get('eval/return', nan):.3f}" + potential_text(row))


def final_line(tag: str, result: TrainResult) -> str:
    """The final evaluation as a log line."""
    f = result.final_eval
    if "success_once" not in f:
        return f"[{tag}] done ({f.get('wall_s', float('nan')):.0f} s; no final evaluation)"
    return (f"[{tag}] final ({int(f['eval_envs'])} eval envs): success_once "
            f"{f['success_once']:.3f} success_at_end {f['success_at_end']:.3f} "
            f"return {f['return']:.3f}  ({f['wall_s']:.0f} s)")


class EvalLines(Callback):
    """One line per evaluation and one for the final evaluation, through ``log``."""

    def __init__(self, log=print):
        self.log = log
        self.tag = ""

    def on_start(self, run: RunInfo) -> None:
        """Remember the run's tag; log where the completion bonus is read (Reward-Zero)."""
        self.tag = run.tag
        if run.reward_config is not None:
            self.log(f"[{self.tag}] completion bonus: {threshold_text(run.reward_config)}")

    def on_eval(self, row: dict[str, float]) -> None:
        """Log the row's headline numbers (the untrained step-0 row too)."""
        self.log(eval_line(self.tag, row))

    def on_end(self, result: TrainResult) -> None:
        """Log the final evaluation."""
        self.log(final_line(self.tag, result))


class CompileTime(Callback):
    """After the first epoch, logs its wall time and how much of it JAX spent tracing,
    lowering and compiling (``jax.monitoring`` durations; 0 s when the persistent cache
    held every program)."""

    def __init__(self, log=print):
        self.log = log
        self.seconds = 0.0
        self._t0 = 0.0
        self._start = 0
        self._listening = False

    def _listen(self, event: str, duration: float, **_) -> None:
        if event in COMPILE_EVENTS:
            self.seconds += duration

    def on_start(self, run: RunInfo) -> None:
        """Start counting compile time."""
        import jax

        self._t0, self._start, self.seconds = time.time(), run.start_step, 0.0
        jax.monitoring.register_event_duration_secs_listener(self._listen)
        self._listening = True

    def on_eval(self, row: dict[str, float]) -> None:
        """At the first trained row: log the first epoch's time and its compile share."""
        if self._listening and row["step"] > self._start:
            self._stop()
            self.log(f"first epoch: {time.time() - self._t0:.1f} s, of which {self.seconds:.1f}"
                     " s tracing and compiling (later epochs reuse the compiled programs)")

    def on_end(self, result: TrainResult) -> None:
        """Stop counting (a run without a trained row)."""
        self._stop()

    def _stop(self) -> None:
        if self._listening:
            import jax

            jax.monitoring.unregister_event_duration_listener(self._listen)
            self._listening = False


class ProgressBar(Callback):
    """A tqdm bar over env steps, with one log line per evaluation."""

    def __init__(self, *, lines: bool = True):
        self.lines = lines
        self.bar = None
        self.last = 0
        self.tag = ""

    def on_start(self, run: RunInfo) -> None:
        """Open the bar at the run's start step."""
        from tqdm import tqdm

        self.tag, self.last = run.tag, run.start_step
        total = run.end_step or run.config.ppo.num_timesteps
        self.bar = tqdm(total=total, initial=self.last, desc=self.tag,
                        unit="step", unit_scale=True, file=sys.stdout)
        rc = run.reward_config
        if self.lines and rc is not None:
            self.bar.write(f"[{self.tag}] completion bonus: {threshold_text(rc)}")

    def on_eval(self, row: dict[str, float]) -> None:
        """Advance the bar and print the row's headline numbers."""
        step = int(row["step"])
        self.bar.update(step - self.last)
        self.last = step
        nan = float("nan")
        self.bar.set_postfix(sps=f"{row.get('env_steps_per_s', nan):.0f}",
                             success=f"{row.get('eval/success_once', nan):.2f}")
        if self.lines and step > 0:
            self.bar.write(eval_line(self.tag, row))

    def on_end(self, result: TrainResult) -> None:
        """Close the bar and print the final evaluation."""
        self.bar.close()
        print(final_line(self.tag, result))
