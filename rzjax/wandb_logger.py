"""``WandbLogger``: a run's rows, final evaluation and videos in Weights & Biases (optional).

A ``Callback`` like the others: ``on_start`` opens a W&B run named after the run folder with the
run's metadata as its config, ``on_eval`` logs every row at its env step, ``on_end`` logs the
final evaluation as the run summary (and the videos of ``<run_dir>/videos``) and finishes.
``mode="offline"`` writes under ``<run_dir>/wandb`` without network (``wandb sync`` uploads it
later). W&B is an extra (``pip install 'rzjax[wandb]'``), not a dependency: without it the
logger raises ImportError naming that command, before training starts.
"""

from __future__ import annotations

import json
import os
from typing import Any

from rzjax.experiment import Callback, RunInfo, TrainResult

__all__ = ["WANDB_DEFAULTS", "WANDB_MODES", "WandbLogger"]

WANDB_MODES = ("online", "offline")
WANDB_DEFAULTS = {"project": "rzjax", "mode": "online"}


def _import_wandb():
    try:
        import wandb
    except ImportError:
        raise ImportError("W&B logging needs the wandb package: pip install 'rzjax[wandb]' "
                          "(or pip install wandb)") from None
    return wandb


class WandbLogger(Callback):
    """Logs a run to W&B: ``project``, ``mode`` ("online" or "offline"), ``run_dir`` (the run
    folder: names the W&B run, holds ``wandb/``); ``settings`` go to ``wandb.init``."""

    def __init__(self, project: str = WANDB_DEFAULTS["project"],
                 mode: str = WANDB_DEFAULTS["mode"], run_dir: str | None = None,
                 **settings: Any):
        if mode not in WANDB_MODES:
            raise ValueError(f"WandbLogger mode={mode!r} is not one of {', '.join(WANDB_MODES)}")
        if not isinstance(project, str) or not project.strip():
            raise ValueError(f"WandbLogger project={project!r} must be a non-empty name")
        self._wandb = _import_wandb()  # fail before training, not after it
        self.project, self.mode, self.settings = project, mode, settings
        self.run_dir = None if run_dir is None else os.path.abspath(run_dir)
        self.run = None

    def on_start(self, run: RunInfo) -> None:
        """Open the W&B run with the run's settings as its config."""
        from rzjax.callbacks import run_metadata

        config = json.loads(json.dumps(run_metadata(run.config, run.env, run.reward_model),
                                       default=str))
        name = os.path.basename(self.run_dir) if self.run_dir else run.tag
        kwargs: dict[str, Any] = {"project": self.project, "mode": self.mode, "name": name,
                                  "config": config, **self.settings}
        if self.run_dir:
            os.makedirs(self.run_dir, exist_ok=True)
            kwargs.setdefault("dir", self.run_dir)
        self.run = self._wandb.init(**kwargs)

    def on_eval(self, row: dict[str, float]) -> None:
        """Log the row at its env step."""
        self.run.log({k: v for k, v in row.items() if k != "step"}, step=int(row["step"]))

    def on_end(self, result: TrainResult) -> None:
        """Final evaluation into the summary, the run's videos logged, the run finished."""
        for k, v in result.final_eval.items():
            self.run.summary[f"final/{k}"] = v
        index = os.path.join(self.run_dir, "videos", "videos.json") if self.run_dir else ""
        if os.path.isfile(index):  # VideoRecorder's videos, at the last step (W&B steps only grow)
            with open(index, encoding="utf-8") as f:
                entries = json.load(f)
            self.run.log({f"videos/step{e['step']:012d}": self._wandb.Video(
                os.path.join(self.run_dir, e["file"]), format="mp4") for e in entries})
        self.run.finish()
