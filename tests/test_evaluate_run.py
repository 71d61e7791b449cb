"""From a trained run to a watched policy (CPU, the point_mass toy, one small CLI run):
load_policy, Brax's own load_policy on our checkpoints, python -m rzjax.evaluate, training
videos, what the CLI prints, and who can read the run's files."""

import contextlib
import io
import json
import os
import stat

import cv2
import jax
import numpy as np
import pytest
from brax.training.agents.ppo import checkpoint as brax_ppo_checkpoint

import rzjax
from rzjax import evaluate_cli, train_cli
from rzjax.errors import UserError
from rzjax.evaluate import evaluate_policy

EVALS = 3
ARGS = ["--task", "point_mass", "--reward", "dense", "--num-envs", "8", "--num-minibatches",
        "4", "--unroll-length", "5", "--num-evals", str(EVALS), "--eval-envs", "4",
        "--final-eval-envs", "6", "--hidden", "16", "16", "--updates-per-batch", "2",
        "--steps", "1500", "--no-progress", "--video-every", "1", "--video-episodes", "2",
        "--video-size", "24", "--set", "task.episode_length=20"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """(run folder, what the CLI printed): one run, umask 022."""
    out = tmp_path_factory.mktemp("runs")
    old = os.umask(0o022)
    buf = io.StringIO()
    try:
        with contextlib.redirect_stdout(buf):
            assert train_cli.main(ARGS + ["--out", str(out)]) == 0
    finally:
        os.umask(old)
    return out / "point_mass_dense_seed0", buf.getvalue()


def _video(path):
    cap = cv2.VideoCapture(str(path))
    frames = []
    ok, frame = cap.read()
    while ok:
        frames.append(frame)
        ok, frame = cap.read()
    cap.release()
    return np.stack(frames)


def test_load_policy_reproduces_the_final_evaluation(trained):
    run, _ = trained
    loaded = rzjax.load_policy(run)
    final = json.loads((run / "final.json").read_text())
    steps = sorted(int(d) for d in os.listdir(run / "checkpoints"))
    assert loaded.step == steps[-1] and loaded.env.episode_length == 20
    got = evaluate_policy(loaded, int(final["eval_envs"]))
    for key in ("success_once", "success_at_end", "return", "return_std"):
        assert got[key] == pytest.approx(final[key], rel=1e-6), key
    obs = jax.vmap(loaded.env.reset)(jax.random.split(jax.random.PRNGKey(1), 5)).obs
    action, _ = jax.jit(loaded.policy)(obs, jax.random.PRNGKey(0))
    assert action.shape == (5, 2) and np.all(np.abs(np.asarray(action)) <= 1.0)
    earlier = rzjax.load_policy(run, steps[0])
    assert earlier.step == steps[0]
    assert not np.allclose(earlier.policy(obs, jax.random.PRNGKey(0))[0], action)
    with pytest.raises(UserError, match="no complete checkpoint at step 7; steps: "):
        rzjax.load_policy(run, 7)


def test_brax_load_policy_reads_our_checkpoints(trained):
    run, _ = trained
    loaded = rzjax.load_policy(run)
    assert (run / "checkpoints" / f"{loaded.step:012d}" / "ppo_network_config.json").is_file()
    brax_policy = brax_ppo_checkpoint.load_policy(loaded.checkpoint)
    obs = jax.vmap(loaded.env.reset)(jax.random.split(jax.random.PRNGKey(2), 4)).obs
    key = jax.random.PRNGKey(3)
    np.testing.assert_array_equal(np.asarray(brax_policy(obs, key)[0]),
                                  np.asarray(loaded.policy(obs, key)[0]))


def test_evaluate_command_writes_results_and_a_video(trained, tmp_path, capsys):
    run, _ = trained
    out = tmp_path / "eval"
    assert evaluate_cli.main([str(run), "--eval-envs", "6", "--video-episodes", "2",
                              "--video-size", "24", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    step = rzjax.load_policy(run).step
    record = json.loads((out / f"step{step:012d}.json").read_text())
    final = json.loads((run / "final.json").read_text())
    assert record["success_once"] == pytest.approx(final["success_once"])
    assert record["return"] == pytest.approx(final["return"], rel=1e-6)
    assert {"success_once_std", "success_at_end", "return_std", "eval_envs"} <= set(record)
    frames = _video(record["video"])
    assert frames.shape == (21, 24 + 4, 2 * (24 + 4), 3)  # reset frame + 20 steps, 2 episodes
    assert "success_once" in printed and str(out) in printed
    with pytest.raises(SystemExit) as e:
        evaluate_cli.main([str(tmp_path / "nowhere")])
    assert e.value.code == 2


def test_training_films_every_epoch_and_lists_the_videos(trained):
    run, _ = trained
    index = json.loads((run / "videos" / "videos.json").read_text())
    steps = sorted(int(d) for d in os.listdir(run / "checkpoints"))
    assert [v["step"] for v in index] == steps  # every epoch; the final one not twice
    for entry in index:
        frames = _video(run / entry["file"])
        assert frames.shape == (21, 28, 56, 3)
        assert len(entry["success_once"]) == len(entry["return"]) == 2
    events = b"".join((run / "tb" / f).read_bytes() for f in os.listdir(run / "tb"))
    assert b"videos/frames" in events and b"videos/file" in events


def test_the_cli_says_what_it_does(trained):
    run, printed = trained
    assert f"run folder: {run}" in printed
    assert "tensorboard --logdir" in printed
    assert "ppo: num_timesteps=1500, num_envs=8" in printed and "episode_length=20" in printed
    assert "first epoch:" in printed and "tracing and compiling" in printed
    rows = [ln for ln in printed.splitlines() if ln.startswith("[point_mass dense") and
            " step " in ln]
    assert len(rows) == EVALS  # one line per evaluation without the bar
    trained_steps = sorted(int(d) for d in os.listdir(run / "checkpoints"))[-1]
    assert trained_steps != 1500  # Brax rounded it ...
    assert f"note: trained {trained_steps:,} env steps for --steps 1,500" in printed  # ... said
    assert f"videos: {run / 'videos'}" in printed


def test_run_files_are_readable_by_the_group(trained):
    run, _ = trained
    files = [os.path.join(root, f) for root, _, names in os.walk(run) for f in names]
    assert len(files) > 10
    for path in files:
        mode = stat.S_IMODE(os.stat(path).st_mode)
        assert mode & 0o044 == 0o044, (oct(mode), path)  # umask 022: group and others read
