"""CLI smoke run on CPU (toy task, tiny random CLIP, 32 px) + resume, flag errors, plots."""

import json
import os

import numpy as np
import pytest

from rzjax import clip, train_cli
from rzjax.clip import RANDOM_FIXTURE_LABEL
from rzjax.metrics_log import read_csv
from rzjax.plots import mean_std_curve, plot_compare

SMALL = [
    "--task", "point_mass", "--reward", "dense+zero", "--clip", "tiny-random",
    "--resolution", "32", "--num-envs", "8", "--num-minibatches", "4", "--unroll-length", "5",
    "--num-evals", "3", "--eval-envs", "4", "--final-eval-envs", "4", "--hidden", "16", "16",
    "--updates-per-batch", "2", "--no-progress", "--no-video",
]


def _json(path):
    with open(path) as f:
        return json.load(f)


def test_cli_smoke_run_and_resume(tmp_path, capsys):
    out = str(tmp_path / "run")
    assert train_cli.main(SMALL + ["--steps", "2000", "--out", out]) == 0
    run = os.path.join(out, "point_mass_dense_zero_seed0")
    for name in ("metrics.csv", "metadata.json", "final.json", "learning_curves.png",
                 "training_dynamics.png"):
        assert os.path.exists(os.path.join(run, name)), name
    assert any(f.startswith("events") for f in os.listdir(os.path.join(run, "tb")))
    assert not os.path.exists(os.path.join(run, "videos"))  # --no-video: off with one flag
    ckpts = sorted(os.listdir(os.path.join(run, "checkpoints")))
    assert ckpts and int(ckpts[-1]) >= 2000
    with open(os.path.join(run, "metrics.csv")) as f:
        assert RANDOM_FIXTURE_LABEL in f.readline()
    assert RANDOM_FIXTURE_LABEL in capsys.readouterr().out
    rows = read_csv(os.path.join(run, "metrics.csv"))
    keys = set().union(*rows)
    for k in ("eval/success_once", "eval/success_at_end", "eval/return", "training/v_loss",
              "training/policy_loss", "training/entropy_loss", "training/kl_mean",
              "episode/reward/zero", "episode/potential", "env_steps_per_s",
              "episode/potential/mean", "episode/potential/min", "episode/potential/max",
              "episode/activation/mean"):
        assert k in keys, k
    assert all(r["episode/potential/min"] <= r["episode/potential/mean"]
               <= r["episode/potential/max"] for r in rows if "episode/potential/mean" in r)
    assert _json(os.path.join(run, "metadata.json"))["tau_span"] is None  # absolute tau
    final = _json(os.path.join(run, "final.json"))
    assert {"success_once", "success_at_end", "return"} <= set(final)
    assert final["reward_model"] == clip.describe(clip.load("tiny-random").config)
    # 2000 steps are 2 whole epochs of 1000 here: nothing rounded, every record says 2000
    assert final["steps"] == rows[-1]["step"] == int(ckpts[-1]) == 2000
    assert _json(os.path.join(run, "metadata.json"))["trained_steps"] == 2000

    # --resume continues from the newest checkpoint and appends to the same CSV; Brax trains
    # the 1000 steps left as 2 epochs of 13 updates of 40 steps: 3040, said and recorded
    assert train_cli.main(SMALL + ["--steps", "3000", "--out", out, "--resume"]) == 0
    err = capsys.readouterr().err
    assert ("note: Brax trains whole epochs: num_timesteps 3000 becomes 3040 (2 epochs of 520 "
            "env steps from step 2000); the records state 3040") in err, err
    meta = _json(os.path.join(run, "metadata.json"))
    assert meta["resumed_from"].endswith(ckpts[-1])
    assert meta["trained_steps"] == meta["resumes"][-1]["trained_steps"] == 3040
    rows2 = read_csv(os.path.join(run, "metrics.csv"))
    assert len(rows2) > len(rows) and rows2[-1]["step"] == 3040
    assert int(sorted(os.listdir(os.path.join(run, "checkpoints")))[-1]) == 3040
    final = _json(os.path.join(run, "final.json"))
    assert final["steps"] == 3040 and final["num_timesteps"] == 3000
    assert os.listdir(run).count(".rzjax-claim") == 1  # the claim file, released (empty)
    assert os.path.getsize(os.path.join(run, ".rzjax-claim")) == 0


def test_bad_flags_exit_2_with_message(capsys):
    with pytest.raises(SystemExit) as e:
        train_cli.main(["--task", "point_mass", "--num-envs", "6", "--num-minibatches", "4"])
    assert e.value.code == 2
    assert "multiple of num_envs" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        train_cli.main(["--task", "point_mass", "--interval", "0"])
    assert e.value.code == 2 and "interval" in capsys.readouterr().err


def test_missing_weights_exit_2_with_fetch_command(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("RZJAX_CACHE_DIR", str(tmp_path / "empty"))
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    code = train_cli.main(["--task", "point_mass", "--clip", "ViT-B-32", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2
    assert "--clip tiny-random" in err and "--potential oracle" in err


def test_compare_plot_mean_std(tmp_path):
    runs = [[{"step": 0.0, "eval/success_once": 0.0}, {"step": 10.0, "eval/success_once": s}]
            for s in (0.2, 0.4)]
    x, m, s = mean_std_curve(runs, "eval/success_once")
    np.testing.assert_allclose(x, [0, 10])
    np.testing.assert_allclose(m, [0.0, 0.3])
    np.testing.assert_allclose(s, [0.0, 0.1], atol=1e-12)
    path = plot_compare({"dense": runs, "dense+zero": runs}, str(tmp_path / "c.png"), "t")
    assert os.path.getsize(path) > 1000


def test_many_envs_on_cpu_get_a_note(tmp_path, capsys):
    # an existing run folder stops the CLI after the note, before any compilation
    (tmp_path / "push_cube_dense_seed0").mkdir()
    (tmp_path / "push_cube_dense_seed0" / "metrics.csv").write_text("step\n")
    code = train_cli.main(["--task", "push_cube", "--reward", "dense", "--out", str(tmp_path),
                           "--no-progress"])
    err = capsys.readouterr().err
    assert code != 0
    assert "training push_cube with 4096 envs on a CPU" in err
    code = train_cli.main(["--task", "push_cube", "--reward", "dense", "--out", str(tmp_path),
                           "--no-progress", "--num-envs", "8"])
    assert "envs on a CPU" not in capsys.readouterr().err


def test_tau_mode_flag_and_relative_clip_without_reference(tmp_path, capsys):
    parser = train_cli.build_parser()
    (cfg,) = train_cli.experiment_configs(parser.parse_args(["--task", "point_mass",
                                                             "--tau-mode", "relative"]))
    assert cfg.reward.tau_mode == "relative" and cfg.reward.tau_span is None
    (cfg,) = train_cli.experiment_configs(parser.parse_args(
        ["--task", "point_mass", "--set", "reward.tau_span=0.2"]))
    assert cfg.reward.tau_mode == "absolute" and cfg.reward.tau_span == 0.2  # the default
    with pytest.raises(SystemExit) as e:
        train_cli.main(["--task", "point_mass", "--tau-mode", "fraction"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and len(err.strip().splitlines()) == 1 and "--tau-mode" in err
    # point_mass has no stored reference episodes: one line naming the fix, no traceback
    code = train_cli.main(SMALL + ["--steps", "100", "--tau-mode", "relative",
                                   "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code != 0 and "Traceback" not in err
    assert "reward.tau_span" in err and "point_mass" in err
