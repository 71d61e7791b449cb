"""Run folders never lose or mix data; bad CLI input is one line (issue: runs and inputs).

Checkpoints here are real Brax checkpoints of tiny parameter trees (no training), so these
tests are fast; the end-to-end CLI run with resume lives in test_train_cli.py.
"""

import functools
import json
import os

import jax.numpy as jnp
import numpy as np
import pytest
from brax.training import checkpoint as brax_ckpt
from brax.training.acme import running_statistics, specs
from brax.training.agents.ppo import networks as ppo_networks

from rzjax import atomic, run_folder, train, train_cli
from rzjax.errors import UserError
from rzjax.metrics_log import RunLogger, read_csv

META = {"task": "point_mass", "reward": "dense", "seed": 0, "ppo": {"num_timesteps": 1000,
        "learning_rate": 3e-4}, "reward_zero": None, "task_overrides": {}, "clip": "ViT-B-32",
        "goal": ["g"]}
SMALL = ["--task", "point_mass", "--reward", "dense", "--num-envs", "8", "--num-minibatches",
         "4", "--unroll-length", "5", "--num-evals", "3", "--no-progress", "--no-video"]


def _save(ckpt_dir, step):
    cfg = brax_ckpt.network_config(observation_size=3, action_size=2,
                                   normalize_observations=False,
                                   network_factory=functools.partial(
                                       ppo_networks.make_ppo_networks))
    norm = running_statistics.init_state(specs.Array((3,), jnp.float32))
    params = (norm, {"w": jnp.full(3, float(step))}, {"b": jnp.zeros(2)})
    brax_ckpt.save(ckpt_dir, step, params, cfg)
    return os.path.join(ckpt_dir, f"{step:012d}")


def _run(tmp_path, steps=(100, 200)):
    out = tmp_path / "run"
    out.mkdir()
    (out / "metadata.json").write_text(json.dumps(META))
    logger = RunLogger(str(out), "task=point_mass")
    for s in (0, *steps):
        logger.log(s, {"eval/return": float(s)})
    logger.close()
    for s in steps:
        _save(str(out / "checkpoints"), s)
    return out


def test_rerun_into_existing_run_is_refused_and_overwrite_clears(tmp_path):
    out = _run(tmp_path)
    with pytest.raises(run_folder.RunExistsError, match="resume=True.*overwrite=True"):
        run_folder.prepare(str(out), META, resume=False, overwrite=False)
    start = run_folder.prepare(str(out), META, resume=False, overwrite=True, log=lambda m: None)
    assert start.checkpoint is None and not (out / "checkpoints").exists()


def test_resume_falls_back_past_corrupt_and_empty_checkpoints(tmp_path):
    out = _run(tmp_path)
    ckpts = out / "checkpoints"
    (ckpts / f"{300:012d}").mkdir()  # empty numeric folder: not the newest
    bad = ckpts / f"{200:012d}"
    for f in bad.rglob("*"):  # a damaged data file under an intact commit marker
        if f.is_file() and f.parent.name == "d":
            f.write_bytes(b"garbage")
    notes = []
    start = run_folder.prepare(str(out), META, resume=True, overwrite=False, log=notes.append)
    assert start.step == 100 and start.checkpoint.endswith(f"{100:012d}")
    assert [r["step"] for r in start.rows] == [0, 100]  # rows after the checkpoint dropped
    assert any("incomplete" in n for n in notes) and any("does not load" in n for n in notes)


def test_resume_without_checkpoint_starts_over_without_duplicate_rows(tmp_path):
    out = _run(tmp_path, steps=())
    notes = []
    start = run_folder.prepare(str(out), META, resume=True, overwrite=False, log=notes.append)
    assert start.checkpoint is None and start.rows == []
    assert any("starting over" in n for n in notes)


def test_resume_with_other_settings_keeps_the_recorded_metadata(tmp_path):
    out = _run(tmp_path)
    before = (out / "metadata.json").read_text()
    other = {**META, "ppo": {**META["ppo"], "learning_rate": 0.01, "num_timesteps": 300}}
    with pytest.raises(UserError, match="ppo.learning_rate"):
        run_folder.prepare(str(out), other, resume=True, overwrite=False)
    assert (out / "metadata.json").read_text() == before
    budget_only = {**META, "ppo": {**META["ppo"], "num_timesteps": 300}}
    assert run_folder.prepare(str(out), budget_only, resume=True, overwrite=False,
                              log=lambda m: None).step == 200


def test_out_on_a_file_is_one_clear_error(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(UserError, match="is a file"):
        run_folder.prepare(str(f), META, resume=False, overwrite=False)


def test_csv_is_atomic_and_the_reader_rejects_a_damaged_row(tmp_path):
    logger = RunLogger(str(tmp_path), "h")
    logger.log(0, {"a": 1.0})
    logger.log(10, {"a": 2.0, "b": 3.0})
    assert [r["step"] for r in read_csv(str(tmp_path / "metrics.csv"))] == [0, 10]
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]
    with open(tmp_path / "metrics.csv", "a") as f:
        f.write("20,4.0\n")  # a row cut mid-write
    with pytest.raises(ValueError, match="row 4"):
        read_csv(str(tmp_path / "metrics.csv"))


def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path):
    p = tmp_path / "final.json"
    atomic.write_json(str(p), {"ok": 1})

    class Boom:
        def __str__(self):
            raise RuntimeError("cut")

    with pytest.raises(RuntimeError):
        atomic.write_json(str(p), {"bad": Boom()})
    assert json.loads(p.read_text()) == {"ok": 1}
    assert os.listdir(tmp_path) == ["final.json"]


@pytest.mark.parametrize("flags, message", [
    (["--weight", "nan"], "not finite"), (["--alpha", "inf"], "not finite"),
    (["--seeds", "0", "0"], "repeats a seed"), (["--goal", ""], "non-empty"),
    (["--resume", "--overwrite"], "contradict"),
])
def test_bad_flags_are_one_line(flags, message, tmp_path, capsys):
    try:
        code = train_cli.main(SMALL + ["--out", str(tmp_path)] + flags)
    except SystemExit as e:  # argparse's usage errors
        code = e.code
    err = capsys.readouterr().err
    assert code != 0 and message in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_existing_run_refused_in_one_line(tmp_path, capsys):
    run = tmp_path / "point_mass_dense_seed0"
    run.mkdir()
    (run / "metadata.json").write_text(json.dumps(META))
    assert train_cli.main(SMALL + ["--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error:") and "--overwrite" in err and "Traceback" not in err


def test_ctrl_c_names_the_last_checkpoint(tmp_path, monkeypatch, capsys):
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(train, "train", interrupted)
    assert train_cli.main(SMALL + ["--out", str(tmp_path)]) == 130
    assert "interrupted: no checkpoint was written" in capsys.readouterr().err


def test_code_version_names_the_package():
    assert run_folder.code_version().startswith("0.")
    assert np.isfinite(float(run_folder.code_version().split("+")[0].split(".")[0]))
