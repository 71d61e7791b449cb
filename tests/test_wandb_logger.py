"""Optional W&B logging through the callback interface, in offline mode (no network, no
training: the callbacks are driven by hand with a run's rows)."""

import glob
import os
import sys
from pathlib import Path

import pytest

from rzjax.experiment import RunInfo, TrainResult, experiment
from rzjax.tasks.point_mass import PointMass

ROWS = [{"step": 0.0, "eval/success_once": 0.0}, {"step": 100.0, "eval/success_once": 0.5,
                                                   "training/total_loss": 1.5}]


def _run_info():
    config = experiment("point_mass", "dense", seed=3)
    return RunInfo(config=config, env=PointMass(physics="euler"), reward_model="none",
                   network_factory=config.ppo.network_factory(), episode_length=50)


def test_offline_run_records_config_rows_and_summary(tmp_path, monkeypatch):
    wandb = pytest.importorskip("wandb", reason="wandb is an optional extra: "
                                "pip install 'rzjax[wandb]'")
    from rzjax.wandb_logger import WandbLogger

    monkeypatch.setenv("WANDB_SILENT", "true")
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    run_dir = tmp_path / "point_mass_dense_seed3"
    logger = WandbLogger(project="rzjax-test", mode="offline", run_dir=str(run_dir))
    logger.on_start(_run_info())
    assert logger.run.config["seed"] == 3 and logger.run.config["task"] == "point_mass"
    assert logger.run.name == "point_mass_dense_seed3"
    for row in ROWS:
        logger.on_eval(row)
    logger.on_end(TrainResult(None, None, ROWS, {"success_once": 0.75, "wall_s": 2.0}))
    assert wandb.run is None  # finished
    wandb.teardown()  # waits for W&B's writer process, as its exit hook does at process end
    files = glob.glob(str(run_dir / "wandb" / "offline-run-*" / "*.wandb"))
    assert len(files) == 1 and os.path.getsize(files[0]) > 0
    # the offline record log holds what was logged (wandb ships no Python reader for it)
    data = Path(files[0]).read_bytes()
    for logged in (b"eval/success_once", b"training/total_loss", b"final/success_once",
                   b"0.75", b"point_mass_dense_seed3", b"rzjax-test"):
        assert logged in data, logged


def test_without_wandb_the_logger_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "wandb", None)  # as if not installed
    from rzjax.wandb_logger import WandbLogger

    with pytest.raises(ImportError, match=r"pip install 'rzjax\[wandb\]'"):
        WandbLogger(mode="offline")
    with pytest.raises(ValueError, match="mode='cloud'"):
        WandbLogger(mode="cloud")
