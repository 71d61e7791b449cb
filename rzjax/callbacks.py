"""The callbacks ``python -m rzjax.train`` attaches to ``train``: run folder, checkpoints, bar.

``RunFolder`` writes metadata.json, metrics.csv, TensorBoard, final.json and the plots of one
run; ``Checkpointer`` saves Brax checkpoints (``<step:012d>`` folders); ``ProgressBar`` shows a
tqdm bar with the latest success rate. Each works alone, so a notebook can pick any of them.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from typing import Any

from rzjax.experiment import Callback, ExperimentConfig, RunInfo, TrainResult
from rzjax.run_folder import ResumePoint, atomic_write_json

__all__ = ["Checkpointer", "ProgressBar", "RunFolder", "potential_text", "run_metadata",
           "threshold_text"]


def run_metadata(cfg: ExperimentConfig, env: Any, reward_model: str) -> dict[str, Any]:
    """The JSON-able description of a run (config, goal sentences, code version, devices)."""
    import jax

    from rzjax.run_folder import code_version

    return {"task": cfg.task, "reward": cfg.reward_mode, "seed": cfg.seed,
            "reward_model": reward_model, "ppo": dataclasses.asdict(cfg.ppo),
            "reward_zero": dataclasses.asdict(cfg.reward) if cfg.reward is not None else None,
            "task_overrides": dict(cfg.task_overrides), "clip": cfg.clip,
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
        self.start = start or ResumePoint(None, 0, [], None)
        self.logger = None
        self.metadata: dict[str, Any] = {}
        self.tag = ""

    def on_start(self, run: RunInfo) -> None:
        """Write metadata.json (atomically) and open the logger with the kept rows."""
        from rzjax.logging_utils import RunLogger

        self.tag = run.tag
        meta = {**run_metadata(run.config, run.env, run.reward_model), "resumed_from": None}
        if run.reward_config is not None:  # the span a relative tau used (measured or set)
            meta["tau_span"] = run.reward_config.tau_span
        if self.start.metadata is not None:  # resumed: the recorded config stays the record
            resumes = list(self.start.metadata.get("resumes", []))
            resumes.append({"from": self.start.checkpoint, "step": self.start.step,
                            "num_timesteps": meta["ppo"]["num_timesteps"],
                            "code_version": meta["code_version"], "date": time.strftime("%F %T")})
            meta = {**self.start.metadata, "resumes": resumes,
                    "resumed_from": self.start.checkpoint}
        self.metadata = meta
        os.makedirs(self.out_dir, exist_ok=True)
        atomic_write_json(os.path.join(self.out_dir, "metadata.json"), meta)
        header = (f"task={meta['task']} reward={meta['reward']} seed={meta['seed']} "
                  f"reward_model={meta['reward_model']}")
        self.logger = RunLogger(self.out_dir, header, self.start.rows)

    def on_eval(self, row: dict[str, float]) -> None:
        """Append the row to metrics.csv and TensorBoard."""
        self.logger.log(int(row["step"]), {k: v for k, v in row.items() if k != "step"})

    def on_end(self, result: TrainResult) -> None:
        """Write final.json and the run's plots; close TensorBoard."""
        from rzjax import plots

        meta = self.metadata
        final = {**result.final_eval, "reward_model": meta["reward_model"], "task": meta["task"],
                 "reward": meta["reward"], "seed": meta["seed"]}
        atomic_write_json(os.path.join(self.out_dir, "final.json"), final)
        plots.plot_run(self.logger.rows, self.out_dir, self.tag)
        self.logger.close()


class Checkpointer(Callback):
    """Brax checkpoints (params + network config) under ``ckpt_dir/<step:012d>``."""

    def __init__(self, ckpt_dir: str):
        self.ckpt_dir = os.path.abspath(ckpt_dir)  # orbax refuses relative paths
        self._config = None
        self.last: str | None = None  # the newest checkpoint written by this run

    def on_start(self, run: RunInfo) -> None:
        """Build the network config stored beside every checkpoint."""
        from brax.training import checkpoint as brax_ckpt

        self._config = brax_ckpt.network_config(
            observation_size=run.env.observation_size, action_size=run.env.action_size,
            normalize_observations=run.config.ppo.normalize_observations,
            network_factory=run.network_factory)

    def on_params(self, step: int, params: Any) -> None:
        """Save the parameters of ``step``."""
        from brax.training import checkpoint as brax_ckpt

        brax_ckpt.save(self.ckpt_dir, step, params, self._config)
        self.last = os.path.join(self.ckpt_dir, f"{step:012d}")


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
        self.bar = tqdm(total=run.config.ppo.num_timesteps, initial=self.last, desc=self.tag,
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
            self.bar.write(
                f"[{self.tag}] step {step}: sps {row.get('env_steps_per_s', nan):.0f} "
                f"success_once {row.get('eval/success_once', nan):.3f} "
                f"success_at_end {row.get('eval/success_at_end', nan):.3f} "
                f"return {row.get('eval/return', nan):.3f}" + potential_text(row))

    def on_end(self, result: TrainResult) -> None:
        """Close the bar and print the final evaluation."""
        self.bar.close()
        f = result.final_eval
        print(f"[{self.tag}] final ({int(f['eval_envs'])} eval envs): success_once "
              f"{f['success_once']:.3f} success_at_end {f['success_at_end']:.3f} "
              f"return {f['return']:.3f}  ({f['wall_s']:.0f} s)")
