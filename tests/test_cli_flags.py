"""The training CLI's flags (no training here): every default in --help, one override syntax
for every config field, --config repeats a recorded run, one set of flag names across
commands, and the offline CLIP failure in three lines that name this command's flags."""

import argparse
import dataclasses
import json
import re
import sys

import pytest

from rzjax import overrides, train_cli, train_flags
from rzjax.clip import conversion as clip_conversion
from rzjax.experiment import ExperimentConfig
from rzjax.ppo_config import PPOConfig
from rzjax.reward.config import RewardZeroConfig
from rzjax.tasks import ppo_config


def _configs(argv):
    return train_cli.experiment_configs(train_cli.build_parser().parse_args(argv))


def _options(parser):
    return {s for a in parser._actions for s in a.option_strings}


def test_help_shows_every_default_and_a_line_per_flag(capsys):
    parser = train_cli.build_parser()
    with pytest.raises(SystemExit):
        parser.parse_args(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    formatter = parser._get_formatter()
    no_default = {"--help", "--config", "--set", "--compilation-cache"}  # nothing to show
    for action in parser._actions:
        assert action.help, action.option_strings
        if action.nargs == 0 or no_default & set(action.option_strings):  # switches
            continue
        assert "(default: " in formatter._get_help_string(action), action.option_strings
    # config flags default to "not given"; --help shows the dataclasses' values
    fields = {f for _, f, _ in train_flags.PPO_FLAGS} | {f for _, f, _ in train_flags.REWARD_FLAGS}
    for action in parser._actions:
        if action.dest in fields | {"task", "reward", "clip", "seeds", "potential", "hidden"}:
            assert action.default is None, action.dest
    assert "--alpha ALPHA CLIP-direct goal weight (default: 0.7)" in text
    assert f"(default: {RewardZeroConfig().beta})" in text
    assert "point_mass 256" in text and "push_cube 4096" in text  # --num-envs: the task's


def test_flags_left_out_take_the_dataclass_defaults():
    (config,) = _configs(["--task", "point_mass"])
    assert config.ppo == ppo_config("point_mass")
    assert config.reward == RewardZeroConfig()
    assert (config.clip, config.seed, config.final_eval_envs) == (
        ExperimentConfig.clip, ExperimentConfig.seed, ExperimentConfig.final_eval_envs)


def test_every_config_field_is_settable_with_one_syntax():
    (config,) = _configs([
        "--task", "point_mass", "--steps", "4000", "--eval-envs", "8",
        "--set", "ppo.gae_lambda=0.95", "--set", "ppo.clipping_epsilon=0.3",
        "--set", "ppo.max_grad_norm=None", "--set", "ppo.policy_hidden=[8, 8]",
        "--set", "reward.beta=0.5", "--set", "reward.shadows=false",
        "--set", "task.episode_length=100", "--gamma", "0.97", "--reward-scaling", "2"])
    ppo = config.ppo
    assert (ppo.num_timesteps, ppo.num_eval_envs, ppo.gae_lambda, ppo.clipping_epsilon) == (
        4000, 8, 0.95, 0.3)
    assert ppo.max_grad_norm is None and ppo.policy_hidden == (8, 8)
    assert (ppo.discounting, ppo.reward_scaling) == (0.97, 2.0)
    assert config.reward.beta == 0.5 and config.reward.shadows is False
    assert dict(config.task_overrides) == {"episode_length": 100}
    from rzjax import tasks

    assert tasks.make(config.task, **dict(config.task_overrides)).episode_length == 100
    # --set comes after the flags; aliases of Brax / CleanRL names
    (c,) = _configs(["--task", "point_mass", "--steps", "10", "--set", "ppo.num_timesteps=20"])
    assert c.ppo.num_timesteps == 20
    (c,) = _configs(["--task", "point_mass", "--total-timesteps", "30"])
    assert c.ppo.num_timesteps == 30
    for field in (f.name for f in dataclasses.fields(PPOConfig)):
        assert overrides.check_field(PPOConfig, "ppo", field, getattr(PPOConfig(), field)) \
            == getattr(PPOConfig(), field)


@pytest.mark.parametrize("item, message", [
    ("ppo.gae_lambd=0.9", "PPOConfig has no field 'gae_lambd'"),
    ("ppo.num_envs=eight", "ppo.num_envs='eight': expected int"),
    ("reward.shadows=1", "expected bool"),
    ("task.episode_lenght=10", "PointMassConfig has no field 'episode_lenght'"),
    ("critic.lr=1", "expected task.FIELD=VALUE"),
    ("ppo.num_envs", "expected task.FIELD=VALUE"),
])
def test_bad_overrides_are_one_line_exit_2(item, message, capsys):
    with pytest.raises(SystemExit) as e:
        train_cli.main(["--task", "point_mass", "--set", item])
    err = capsys.readouterr().err
    assert e.value.code == 2 and message in err and len(err.strip().splitlines()) == 1, err


def test_bench_variants_use_the_same_parser():
    sys.path.insert(0, "bench")
    try:
        import learning
    finally:
        sys.path.remove("bench")
    assert learning.parse_variant is overrides.parse_variant
    assert overrides.parse_variant("b:ppo.gae_lambda=0.95,reward.beta=0.5") == (
        "b", {}, {"gae_lambda": 0.95}, {"beta": 0.5})
    bench = learning.build_parser()
    for flag in ("--tasks", "--seeds", "--eval-envs", "--final-eval-envs", "--out"):
        assert flag in _options(bench), flag


def test_flag_names_mean_the_same_in_every_command():
    from rzjax import evaluate_cli

    sys.path.insert(0, "bench")
    try:
        import completion_sense as completion_cli
    finally:
        sys.path.remove("bench")

    train = train_cli.build_parser()
    evaluate = evaluate_cli.build_parser()
    completion = completion_cli.build_parser()
    assert {"--eval-envs", "--final-eval-envs", "--seeds", "--clip-dtype"} <= _options(train)
    assert {"--eval-envs", "--seed", "--out"} <= _options(evaluate)
    assert all(a.help for a in evaluate._actions)
    assert {"--tasks", "--clip-dtype", "--num-seeds"} <= _options(completion)
    assert "--dtype" not in _options(completion)
    args = completion.parse_args(["--tasks", "push_cube", "stack_cube,open_drawer"])
    assert completion_cli.task_names(args.tasks) == ["push_cube", "stack_cube", "open_drawer"]


def test_config_repeats_a_recorded_run(tmp_path):
    from rzjax.callbacks import run_metadata
    from rzjax.tasks.point_mass import PointMass

    recorded = ExperimentConfig(
        task="point_mass", ppo=ppo_config("point_mass", num_envs=16, policy_hidden=(8, 8)),
        reward=RewardZeroConfig(potential="oracle", beta=0.3, mode="zero"), seed=4,
        task_overrides=(("episode_length", 30),), final_eval_envs=12, goal=("reach it",))
    meta = run_metadata(recorded, PointMass(), "oracle")
    run = tmp_path / "run"
    run.mkdir()
    (run / "metadata.json").write_text(json.dumps(meta))
    for source in (str(run), str(run / "metadata.json")):
        (again,) = _configs(["--config", source])
        assert again == recorded
    (changed,) = _configs(["--config", str(run), "--set", "ppo.learning_rate=1e-3", "--beta", "1"])
    assert changed.ppo == dataclasses.replace(recorded.ppo, learning_rate=1e-3)
    assert changed.reward == dataclasses.replace(recorded.reward, beta=1.0)
    with pytest.raises(SystemExit):
        train_cli.main(["--config", str(tmp_path / "nowhere")])
    with pytest.raises(SystemExit):
        train_cli.main(["--config", str(run), "--task", "push_cube"])


def test_settings_lines_show_the_resolved_config():
    (config,) = _configs(["--task", "point_mass", "--set", "ppo.gae_lambda=0.5"])
    text = "\n".join(train_cli.settings_lines(config))
    assert "gae_lambda=0.5" in text and "episode_length=50" in text and "beta=0.1" in text
    assert all(len(line) <= 100 for line in text.splitlines())


def test_offline_weights_fail_fast_in_three_lines(tmp_path, monkeypatch, capsys):
    import huggingface_hub

    calls = []

    def no_hub(repo_id, filename, revision=None, **kwargs):
        calls.append(kwargs.get("local_files_only", False))
        raise OSError("not cached")

    monkeypatch.setattr(huggingface_hub, "hf_hub_download", no_hub)
    monkeypatch.setattr(clip_conversion, "hub_unreachable",
                        lambda *a: "ConnectError: [Errno -2] Name or service not known")
    monkeypatch.setenv("RZJAX_CACHE_DIR", str(tmp_path / "empty"))
    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    monkeypatch.delenv("TRANSFORMERS_OFFLINE", raising=False)
    assert train_cli.main(["--task", "point_mass", "--out", str(tmp_path / "o")]) == 2
    assert calls == [True]  # the cache was asked; no download with retries was attempted
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert 1 <= len(lines) <= 3, err
    folder = str(tmp_path / "empty" / "clip" / "ViT-B-32--timm--vit_base_patch32_clip_224.openai"
                 "--main--open_clip_model")
    assert err.count(folder) == 1 and err.count("ViT-B-32--timm") == 1
    assert "CLIP ViT-B-32" in lines[0] and "Name or service not known" in lines[0]
    assert "--clip tiny-random" in err and "--potential oracle" in err
    assert "HF_HUB_OFFLINE=1" in err and "rzjax.clip.convert" not in err
    used = set(re.findall(r"(?<![\w-])(--[a-z][a-z-]+)", err.replace(folder, "")))
    assert used <= _options(train_cli.build_parser()), used
    # with HF_HUB_OFFLINE set, the hub is not even probed
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setattr(clip_conversion, "hub_unreachable", lambda *a: pytest.fail("probed"))
    assert train_cli.main(["--task", "point_mass", "--out", str(tmp_path / "o")]) == 2
    assert "HF_HUB_OFFLINE is set" in capsys.readouterr().err


def test_finite_float_refuses_nan():
    with pytest.raises(argparse.ArgumentTypeError):
        train_cli.finite_float("nan")


def _action(parser, flag):
    return next(a for a in parser._actions if flag in a.option_strings)


def test_choices_are_the_config_tuples():
    """Every choice list is the config's own tuple, so a new potential or kernel reaches the
    flag (caption included) with no second list to edit."""
    from rzjax.clip.config import ATTENTION_IMPLS, model_names
    from rzjax.reward import config as rc

    parser = train_cli.build_parser()
    for flag, choices in (("--potential", rc.POTENTIALS), ("--reward", rc.REWARD_MODES),
                          ("--tau-mode", rc.TAU_MODES), ("--r-base", rc.R_BASES),
                          ("--clip-dtype", rc.CLIP_DTYPES), ("--clip-attention", ATTENTION_IMPLS)):
        assert _action(parser, flag).choices is choices, flag
    assert "caption" in _action(parser, "--potential").choices
    assert tuple(_action(parser, "--clip").choices) == model_names()
    assert rc.CLIP_ATTENTION is ATTENTION_IMPLS
    assert rc.REWARD_MODES[0] == "dense" and rc.REWARD_MODES[1:] == rc.SHAPING_MODES


def test_reward_modes_translate_one_way_both_directions():
    from rzjax.experiment import experiment
    from rzjax.reward.config import REWARD_MODES, config_for_mode, mode_of

    base = RewardZeroConfig(potential="oracle", beta=0.3)
    for mode in REWARD_MODES:
        assert mode_of(config_for_mode(mode)) == mode
        assert experiment("point_mass", mode, reward_config=base).reward_mode == mode
        (c,) = _configs(["--task", "point_mass", "--reward", mode, "--potential", "oracle",
                         "--beta", "0.3"])
        assert c.reward == config_for_mode(mode, base)
    assert config_for_mode("dense", base) is None
    with pytest.raises(ValueError, match="reward='dense_zero' is not one of dense, zero"):
        config_for_mode("dense_zero")
    assert [c.reward_mode for c in _configs(["--task", "point_mass", "--compare"])] == [
        "dense", "dense+zero"]


def test_a_changed_config_default_reaches_the_command_line(monkeypatch, capsys):
    """No flag repeats a RewardZeroConfig default: change one in the dataclass and the flags
    left out, the reward mode and --help all follow."""
    from rzjax.reward import config as rc

    @dataclasses.dataclass(frozen=True)
    class Changed(RewardZeroConfig):
        alpha: float = 0.3
        interval: int = 7
        mode: str = "zero"

    monkeypatch.setattr(rc, "RewardZeroConfig", Changed)
    (c,) = _configs(["--task", "point_mass"])
    assert (c.reward.alpha, c.reward.interval, c.reward_mode) == (0.3, 7, "zero")
    (c,) = _configs(["--task", "point_mass", "--alpha", "0.5"])  # a flag given overrides
    assert (c.reward.alpha, c.reward.interval) == (0.5, 7)
    with pytest.raises(SystemExit):
        train_cli.build_parser().parse_args(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "CLIP-direct goal weight (default: 0.3)" in text
    assert "(default: zero (RewardZeroConfig.mode)" in text


def test_help_says_why_the_command_line_trains_reward_zero_by_default(capsys):
    from rzjax.experiment import experiment

    with pytest.raises(SystemExit):
        train_cli.build_parser().parse_args(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "The Python API defaults to dense (ExperimentConfig.reward=None" in text
    assert f"(default: {RewardZeroConfig.mode} (RewardZeroConfig.mode)" in text
    assert ExperimentConfig().reward is None and experiment("point_mass").reward is None
    (c,) = _configs(["--task", "point_mass"])
    assert c.reward_mode == RewardZeroConfig.mode == "dense+zero"


def test_switches_left_out_keep_the_config_values():
    (c,) = _configs(["--task", "point_mass"])
    assert c.train_metrics is ExperimentConfig.train_metrics
    assert c.reward.shadows is RewardZeroConfig.shadows
    (c,) = _configs(["--task", "point_mass", "--no-train-metrics", "--no-shadows"])
    assert c.train_metrics is False and c.reward.shadows is False


def test_the_clip_default_is_written_once():
    from rzjax import clip
    from rzjax.clip.config import DEFAULT_MODEL, get_config, model_names

    assert DEFAULT_MODEL in model_names()
    assert ExperimentConfig.clip == DEFAULT_MODEL == get_config().name
    import inspect

    assert inspect.signature(clip.load).parameters["name"].default == DEFAULT_MODEL


def test_ctrl_c_names_the_newest_checkpoint_of_the_run_in_progress():
    from types import SimpleNamespace

    last = train_cli.LastCheckpoint()
    assert last() == "no checkpoint was written by this run"
    last.checkpointer = SimpleNamespace(last=None)
    assert last() == "no checkpoint was written by this run"
    last.checkpointer = SimpleNamespace(last="runs/x/checkpoints/000000001000")
    assert last() == "last checkpoint runs/x/checkpoints/000000001000 (continue with --resume)"
