"""Faults end in one line with the data kept: a run record of the wrong shape, half-written
checkpoint files, a full disk at a checkpoint (simulated, and on a real tiny tmpfs where the
test may mount one); records state the steps Brax really trains."""

import functools
import json
import logging
import os
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from rzjax import run_folder, train_cli
from rzjax.errors import UserError
from rzjax.ppo_config import PPOConfig

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
META = {"task": "point_mass", "reward": "dense", "seed": 0, "ppo": {"num_timesteps": 1000},
        "reward_zero": None, "task_overrides": {}, "clip": "ViT-B-32", "goal": ["g"]}
SMALL = ["--task", "point_mass", "--reward", "dense", "--num-envs", "8", "--num-minibatches",
         "4", "--unroll-length", "5", "--num-evals", "3", "--no-progress"]


def _params(n: int = 3, seed: int = 0):
    import jax.numpy as jnp
    from brax.training import checkpoint as brax_ckpt
    from brax.training.acme import running_statistics, specs
    from brax.training.agents.ppo import networks as ppo_networks

    cfg = brax_ckpt.network_config(observation_size=3, action_size=2,
                                   normalize_observations=False,
                                   network_factory=functools.partial(
                                       ppo_networks.make_ppo_networks))
    norm = running_statistics.init_state(specs.Array((3,), jnp.float32))
    w = np.random.default_rng(seed).normal(size=n).astype(np.float32)
    return (norm, {"w": jnp.asarray(w)}, {"b": jnp.zeros(2)}), cfg


# --- records of the wrong shape ------------------------------------------------------------

@pytest.mark.parametrize("record, problem", [
    ([1, 2, 3], "it holds a JSON list, not an object"),
    ({"task": "point_mass", "ppo": 5}, "fields ['ppo'] have the wrong type"),
    ({"task": "point_mass", "ppo": {}, "resumes": "x"}, "fields ['resumes'] have the wrong type"),
    ({"ppo": {}}, "it has no ['task']"),
])
def test_resume_over_a_record_of_the_wrong_shape_is_one_line(tmp_path, capsys, record, problem):
    run = tmp_path / "point_mass_dense_seed0"
    run.mkdir()
    (run / "metadata.json").write_text(json.dumps(record))
    with pytest.raises(UserError, match="is not an rzjax run record") as e:
        run_folder.prepare(str(run), META, resume=True, overwrite=False)
    assert problem in str(e.value) and "overwrite=True" in str(e.value)
    assert train_cli.main(SMALL + ["--out", str(tmp_path), "--resume"]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert problem in err and "--overwrite" in err
    assert json.loads((run / "metadata.json").read_text()) == record  # the record is kept


def test_resume_past_the_steps_asked_for_is_one_line(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "metadata.json").write_text(json.dumps(META))
    run_folder.save_checkpoint(str(run / "checkpoints"), 1000, *_params())
    with pytest.raises(UserError, match="checkpoint is at step 1000, already past the 1000 steps"):
        run_folder.prepare(str(run), META, resume=True, overwrite=False, log=lambda m: None)


# --- half-written checkpoint data ------------------------------------------------------------

def test_half_written_checkpoint_falls_back_without_orbax_noise(tmp_path, capfd):
    ckpts = tmp_path / "checkpoints"
    for step in (100, 200):
        run_folder.save_checkpoint(str(ckpts), step, *_params(10_000, step))
    for f in (ckpts / f"{200:012d}").rglob("*"):
        if f.is_file() and f.parent.name == "d":  # data files cut in half, commit marker intact
            f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    capfd.readouterr()
    notes = []
    path, step = run_folder.newest_good_checkpoint(str(ckpts), log=notes.append)
    out, err = capfd.readouterr()
    assert (step, path) == (100, str(ckpts / f"{100:012d}"))
    assert notes == [f"skipping checkpoint {ckpts / f'{200:012d}'}: it does not load (ValueError)"]
    assert err == "" and "Event loop is closed" not in out, err


# --- a full disk at a checkpoint -------------------------------------------------------------

def _noisy_full_disk_save(path, step, params, config):
    """What orbax does on a full disk: half a checkpoint, absl ERROR records with tracebacks,
    a stray tensorstore traceback on stderr, then a ValueError (not an OSError)."""
    folder = os.path.join(path, f"{step:012d}.orbax-checkpoint-tmp", "d")
    os.makedirs(folder)
    with open(os.path.join(folder, "part"), "wb") as f:
        f.write(b"\0" * 100)
    err = ValueError('RESOURCE_EXHAUSTED: Error writing "0.mean/0" in OCDBT database: Failed to '
                     "write 678381 bytes to file 14: No space left on device "
                     "[os_error_code='28']")
    for thread in ("array_type_handler", "write_metadata_after_commits"):
        logging.getLogger("absl").error("[thread=%s] _SignalingThread.run() raised an exception",
                                        thread, exc_info=(ValueError, err, None))
    print("Traceback (most recent call last):\nRuntimeError: Event loop is closed",
          file=sys.stderr)
    raise err


def test_full_disk_at_a_checkpoint_is_one_line_and_keeps_the_data(tmp_path, monkeypatch,
                                                                   capfd):
    from brax.training import checkpoint as brax_ckpt

    from rzjax.callbacks import Checkpointer
    from rzjax.metrics_log import RunLogger, read_csv

    logger = RunLogger(str(tmp_path), "h")
    ck = Checkpointer(str(tmp_path / "checkpoints"))
    params, ck._config = _params()
    for step in (0, 10):
        logger.log(step, {"eval/return": float(step)})
    ck.on_params(10, params)
    logger.log(20, {"eval/return": 20.0})
    monkeypatch.setattr(brax_ckpt, "save", _noisy_full_disk_save)
    capfd.readouterr()
    with pytest.raises(run_folder.CheckpointWriteError) as e:
        ck.on_params(20, params)
    out, err = capfd.readouterr()
    assert out == "" and err == "", err  # orbax's records and tracebacks are contained
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("cannot write the checkpoint of step 20 ")
    assert "(No space left on device)" in msg and f"newest checkpoint is {ck.last}" in msg
    assert sorted(os.listdir(tmp_path / "checkpoints")) == [f"{10:012d}"]  # nothing half-made
    assert brax_ckpt.load(ck.last) is not None
    assert [r["step"] for r in read_csv(str(tmp_path / "metrics.csv"))] == [0, 10, 20]
    logger.close()


FULL_DISK = textwrap.dedent("""
    import functools, os, sys
    import jax.numpy as jnp
    import numpy as np
    from brax.training import checkpoint as brax_ckpt
    from brax.training.acme import running_statistics, specs
    from brax.training.agents.ppo import networks as ppo_networks
    from rzjax.cli import run_main
    from rzjax.callbacks import Checkpointer
    from rzjax.metrics_log import RunLogger

    out = sys.argv[1]
    logger = RunLogger(out, "h")
    ck = Checkpointer(os.path.join(out, "checkpoints"))
    ck._config = brax_ckpt.network_config(
        observation_size=3, action_size=2, normalize_observations=False,
        network_factory=functools.partial(ppo_networks.make_ppo_networks))
    w = np.random.default_rng(0).normal(size=150_000).astype(np.float32)  # 600 kB, incompressible
    params = (running_statistics.init_state(specs.Array((3,), jnp.float32)),
              {"w": jnp.asarray(w)}, {"b": jnp.zeros(2)})
    logger.log(0, {"a": 0.0})
    logger.log(10, {"a": 1.0})
    ck.on_params(10, params)

    def fill(leave):
        with open(os.path.join(out, "filler"), "wb", buffering=0) as f:
            try:
                while True:
                    f.write(b"x" * 65536)
            except OSError:
                pass
        os.truncate(os.path.join(out, "filler"), os.path.getsize(os.path.join(out, "filler"))
                    - leave)

    fill(200_000)  # room for the metrics row, not for the checkpoint
    logger.log(20, {"a": 2.0})
    run_main(lambda argv: ck.on_params(20, params), [])
    fill(0)
    run_main(lambda argv: logger.log(30, {"a": 3.0}), [])
    print("done", flush=True)
""")


def _in_tmpfs(script: str, folder: str, size: str = "4m") -> subprocess.CompletedProcess | None:
    """Run `script` with a fresh tmpfs of `size` mounted at `folder` in a private mount
    namespace (unprivileged through a user namespace, or as root); None if neither is allowed."""
    mount = f'mount -t tmpfs -o size={size} tmpfs "$1" && echo mounted && shift && exec "$@"'
    for flags in (["-rm"], ["-m"]):
        cmd = ["unshare", *flags, "sh", "-c", mount, "sh", folder, sys.executable, "-c", script,
               folder]
        try:
            res = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=300)
        except (OSError, subprocess.TimeoutExpired):
            continue
        if res.stdout.startswith("mounted"):
            return res
    return None


def test_full_disk_on_a_real_tmpfs(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    res = _in_tmpfs(FULL_DISK, str(folder))
    if res is None:
        pytest.skip("cannot mount a tmpfs here (no mount namespace); the simulated test runs")
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert "done" in res.stdout and len(lines) == 2, res.stderr
    assert lines[0].startswith("error: cannot write the checkpoint of step 20 "), lines
    assert "No space left on device" in lines[0] and "000000000010" in lines[0]
    assert lines[1].startswith("error: cannot write ") and "metrics.csv" in lines[1]
    assert "it keeps its rows up to step 20" in lines[1]


# --- the steps Brax really trains --------------------------------------------------------------

def _brax_end_step(ppo: PPOConfig, start: int = 0) -> int:
    """brax/training/agents/ppo/train.py's own arithmetic, spelled out (num_evals_after_init
    epochs of ceil(steps / (epochs * env_step_per_training_step * resets)) training steps)."""
    epochs = max(ppo.num_evals - 1, 1)
    unit = ppo.resolved_batch_size * ppo.unroll_length * ppo.num_minibatches
    resets = max(ppo.num_resets_per_eval, 1)
    per_epoch = int(np.ceil((ppo.num_timesteps - start) / (epochs * unit * resets)))
    return start + epochs * per_epoch * unit * resets


@pytest.mark.parametrize("kw, start", [
    (dict(num_timesteps=40, num_envs=8, num_minibatches=4, unroll_length=5, num_evals=3), 0),
    (dict(num_timesteps=2000, num_envs=8, num_minibatches=4, unroll_length=5, num_evals=3), 0),
    (dict(num_timesteps=3000, num_envs=8, num_minibatches=4, unroll_length=5, num_evals=3), 2000),
    (dict(num_timesteps=512, num_envs=8, num_minibatches=4, unroll_length=4, num_evals=20,
          num_resets_per_eval=1), 0),
    (dict(num_timesteps=10_000_000, num_envs=1024, unroll_length=16, num_evals=20), 0),
])
def test_trained_steps_is_what_brax_trains(kw, start):
    ppo = PPOConfig(**kw)
    assert ppo.trained_steps(start) == _brax_end_step(ppo, start) >= ppo.num_timesteps
    note = ppo.rounding_note(start)
    if ppo.trained_steps(start) == ppo.num_timesteps:
        assert note is None
    else:
        assert f"num_timesteps {ppo.num_timesteps} becomes {ppo.trained_steps(start)}" in note


def test_the_issue_example_rounds_40_up_to_80():
    ppo = PPOConfig(num_timesteps=40, num_envs=8, num_minibatches=4, unroll_length=5,
                    num_evals=3)
    assert ppo.trained_steps() == 80 and ppo.epoch_steps() == 40
    assert ppo.rounding_note() == ("Brax trains whole epochs: num_timesteps 40 becomes 80 "
                                   "(2 epochs of 40 env steps); the records state 80")


def test_tmpfs_helper_leaves_nothing_behind(tmp_path):
    """The tmpfs lives in the child's own mount namespace: the folder here stays empty."""
    folder = tmp_path / "m"
    folder.mkdir()
    res = _in_tmpfs("import sys, pathlib; pathlib.Path(sys.argv[1], 'x').write_text('1')",
                    str(folder), "64k")
    if res is None:
        pytest.skip("cannot mount a tmpfs here")
    assert res.returncode == 0 and os.listdir(folder) == []
    shutil.rmtree(folder)


# --- the library's noise switch comes from the caller, never from sys.argv -------------------

def test_noise_switch_is_passed_by_the_command_line_not_read_from_argv(monkeypatch, capsys):
    from rzjax import noise
    from rzjax.cli import run_main

    monkeypatch.delenv("RZJAX_DEBUG", raising=False)
    monkeypatch.setattr(sys, "argv", ["my_script.py", "--debug"])  # a user's own script's flag
    with noise.contained() as held:
        print("an orbax page", file=sys.stderr)
    assert held == ["an orbax page"] and capsys.readouterr().err == ""
    with noise.shown(), noise.contained() as held:
        print("shown", file=sys.stderr)
    assert held == [] and capsys.readouterr().err == "shown\n"

    def main(argv):
        with noise.contained() as held:
            print("page", file=sys.stderr)
        return len(held)

    assert run_main(main, ["--debug"]) == 0  # the CLI's --debug: nothing held
    assert run_main(main, []) == 1
    monkeypatch.setenv("RZJAX_DEBUG", "1")
    assert run_main(main, []) == 0
