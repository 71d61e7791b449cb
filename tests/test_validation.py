"""Every field of every config is checked where the value is built: type and range, one line
naming the field, the value and what it allows; from the command lines the same line (exit 2
for the train CLI) before anything is written."""

import dataclasses
import sys
import typing
from pathlib import Path

import numpy as np
import pytest

from rzjax import clip, tasks, train_cli, validate
from rzjax.clip.config import CLIPConfig
from rzjax.completion import BenchConfig
from rzjax.experiment import ExperimentConfig
from rzjax.ppo_config import PPOConfig
from rzjax.render.options import RenderOptions
from rzjax.reward.config import RewardZeroConfig
from rzjax.validate import ConfigError, ConfigTypeError

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import completion_sense as completion_cli  # noqa: E402  (bench/ is not a package)


def _task_configs():
    return [type(tasks.default_config(n)) for n in tasks.names()]


def _all_rules(cls) -> dict:
    import rzjax.clip.config as clip_cfg
    import rzjax.completion as bench
    import rzjax.experiment as exp
    import rzjax.ppo_config as ppo_cfg
    import rzjax.render.options as render_opts
    import rzjax.reward.config as rz_cfg

    tables = {RewardZeroConfig: rz_cfg.RULES, PPOConfig: ppo_cfg.RULES, ExperimentConfig: exp.RULES,
              CLIPConfig: clip_cfg.RULES, BenchConfig: bench.RULES,
              RenderOptions: render_opts.RULES}
    if cls in tables:
        return tables[cls]
    rules: dict = {}
    for c in reversed(cls.__mro__):
        rules.update(vars(c).get("RULES", {}))
    return rules


CONFIGS = [RewardZeroConfig, PPOConfig, ExperimentConfig, CLIPConfig, BenchConfig, RenderOptions,
           *_task_configs()]
NAMESPACE = {"RewardZeroConfig": RewardZeroConfig}


def _valid(cls):
    if cls is CLIPConfig:
        return clip.get_config("tiny")
    if cls is ExperimentConfig:
        return ExperimentConfig(task="point_mass")
    return cls()


def _wrong_type(tp):
    """A value that no annotation of this kind admits."""
    if tp is bool:
        return "yes"
    if tp in (int, float) or typing.get_origin(tp) is tuple:
        return "0.1"
    return 12345  # strings, config classes, unions of them


@pytest.mark.parametrize("cls", CONFIGS, ids=lambda c: c.__name__)
def test_every_field_refuses_a_value_of_the_wrong_type(cls):
    """Read from the annotations, so a field added later is covered without a new test."""
    hints = typing.get_type_hints(cls, localns=NAMESPACE)
    base = _valid(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        bad = _wrong_type(tp)
        if typing.get_origin(tp) in (typing.Union, type(int | None)):
            args = [a for a in typing.get_args(tp) if a is not type(None)]
            bad = _wrong_type(args[0])
        if tp is typing.Any:
            continue
        with pytest.raises(ConfigTypeError) as e:
            dataclasses.replace(base, **{f.name: bad})
        msg = str(e.value)
        assert msg.startswith(f"{cls.__name__}.{f.name}={bad!r}: must be "), msg
        assert "\n" not in msg and isinstance(e.value, TypeError | ValueError)


@pytest.mark.parametrize("cls", CONFIGS, ids=lambda c: c.__name__)
def test_every_numeric_or_text_field_states_its_range(cls):
    """A new number or string field needs a rule (validate.ANY says 'any value of the type')."""
    assert validate.check_rules_cover(cls, _all_rules(cls), NAMESPACE) == []


@pytest.mark.parametrize("make, names", [
    # the probe's cases (issue 30): types, contents, ranges
    (lambda: RewardZeroConfig(beta="0.1"), "RewardZeroConfig.beta='0.1': must be a finite number"),
    (lambda: RewardZeroConfig(potential="vlmrm", baseline_prompts=("",)), "baseline_prompts=('',)"),
    (lambda: RewardZeroConfig(potential="vlmrm"), 'potential="vlmrm" needs at least one'),
    (lambda: RewardZeroConfig(alpha=float("nan")), "alpha=nan: must be a finite number in [0, 1]"),
    (lambda: PPOConfig(learning_rate=-3e-4), "PPOConfig.learning_rate=-0.0003: must be a finite "
                                             "number > 0"),
    (lambda: PPOConfig(discounting=1.2), "discounting=1.2: must be a finite number in [0, 1]"),
    (lambda: PPOConfig(entropy_cost=-0.01), "entropy_cost=-0.01: must be a finite number >= 0"),
    (lambda: PPOConfig(num_eval_envs=0), "num_eval_envs=0: must be an int >= 1"),
    (lambda: PPOConfig(policy_hidden=(64, 0)), "policy_hidden=(64, 0): must be a tuple of ints, "
                                               "each >= 1"),
    (lambda: PPOConfig(num_evals=1), "num_evals=1: must be an int >= 2"),
    (lambda: PPOConfig(num_envs=6), "num_envs=6: batch_size*num_minibatches"),
    (lambda: ExperimentConfig(task="point_mass", seed=2**64), "seed=18446744073709551616: must "
                                                              "be an int in [0, 2147483647]"),
    (lambda: ExperimentConfig(task="point_mass", seed=-1), "seed=-1"),
    (lambda: ExperimentConfig(task="point_mass", goal=("\x00\x07\x1b",)), "a non-empty sentence"),
    (lambda: ExperimentConfig(task="point_mass", goal="The dot is right"), "goal='The dot is"),
    (lambda: ExperimentConfig(task="point_mass", final_eval_envs=0), "final_eval_envs=0"),
    (lambda: ExperimentConfig(task="point_mass", task_overrides=(("a", 1), ("a", 2))), "once"),
    (lambda: clip.get_config("tiny", patch_size=0), "CLIPConfig.patch_size=0: must be an int >= 1"),
    (lambda: clip.get_config("tiny", patch_size=5), "patch_size=5: must divide image_size=32"),
    (lambda: clip.get_config("tiny", ln_eps=0.0), "ln_eps=0.0: must be a finite number > 0"),
    (lambda: BenchConfig(baselines=(("push_cube", " \t"),)), "baselines="),
    (lambda: BenchConfig(tasks=("push_cube",), baselines=(("no_such", "a cube"),)), "no_such"),
    (lambda: BenchConfig(alphas=(1.5,)), "alphas=(1.5,)"),
    (lambda: tasks.make("push_cube", cube_half_size=-0.02), "cube_half_size=-0.02"),
    (lambda: tasks.make("anymal_reach", goal_x_range=(3.0, 2.0)), "low <= high"),
])
def test_bad_values_are_one_line_naming_field_value_and_rule(make, names):
    with pytest.raises(ConfigError) as e:
        make()
    msg = str(e.value)
    assert names in msg and "\n" not in msg, msg


def test_task_overrides_are_checked_when_the_experiment_is_built():
    with pytest.raises(ConfigError, match="PushCubeConfig.cube_half_size=-1.0: must be a finite"):
        ExperimentConfig(task="push_cube", task_overrides=(("cube_half_size", -1.0),))
    for task in ("push_cube", "point_mass"):
        with pytest.raises(ValueError, match=r"unknown override\(s\) \['bogus'\]"):
            ExperimentConfig(task=task, task_overrides=(("bogus", 1),))


def test_unknown_keys_are_refused_one_way_everywhere():
    """One check (validate.check_known) for task overrides, PPO fields and CLIP config keys."""
    expect = r"unknown {} \['bogus'\]{}; valid: [a-z_]+, "
    with pytest.raises(ValueError, match=expect.format(r"override\(s\)", " for task 'push_cube'")):
        tasks.make("push_cube", bogus=1)
    with pytest.raises(ValueError, match=expect.format(r"override\(s\)", " for task 'push_cube'")):
        tasks.make_config("push_cube", bogus=1)
    with pytest.raises(ValueError, match=expect.format(r"PPO field\(s\)", "")):
        tasks.ppo_config("push_cube", bogus=1)
    with pytest.raises(ValueError, match=expect.format("CLIPConfig keys", "")):
        CLIPConfig.from_dict({**clip.get_config("tiny").to_dict(), "bogus": 1})
    validate.check_known(["a"], {"a", "b"}, "thing")  # known: nothing raised


def test_values_are_normalised_as_they_pass():
    rz = RewardZeroConfig(beta=1, baseline_prompts=["a robot arm"], interval=np.int64(3))
    assert rz.beta == 1.0 and isinstance(rz.beta, float)
    assert rz.baseline_prompts == ("a robot arm",) and type(rz.interval) is int
    assert hash(PPOConfig(policy_hidden=[8, 8])) == hash(PPOConfig(policy_hidden=(8, 8)))
    assert RewardZeroConfig(shadows=np.False_).shadows is False
    with pytest.raises(ConfigTypeError, match="shadows=1: must be a bool"):
        RewardZeroConfig(shadows=1)  # 1 is no bool
    with pytest.raises(ConfigTypeError, match="interval=True: must be an int"):
        RewardZeroConfig(interval=True)  # nor is True an int


def test_reward_zero_goal_is_checked_whatever_the_potential():
    from rzjax.reward import RewardZero
    from rzjax.tasks.point_mass import PointMass

    env = PointMass(physics="euler")
    for goal in (123, "", "\x01\x02", ["ok", "  "]):
        with pytest.raises(ConfigError, match="goal=.*must be a sentence or a list of sentences"):
            RewardZero.create(env, config=RewardZeroConfig(potential="oracle"), goal=goal)


def test_writable_folder_refuses_files_and_paths_under_files(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ConfigError, match="is a file; pass a folder path"):
        validate.writable_folder(f, "--out")
    with pytest.raises(ConfigError, match="is a file, so no folder can be made there"):
        validate.writable_folder(f / "sub" / "dir", "--out")
    validate.writable_folder(tmp_path / "new" / "dir", "--out")  # makes nothing
    assert not (tmp_path / "new").exists()


SMALL = ["--task", "point_mass", "--reward", "dense", "--num-envs", "8", "--num-minibatches",
         "4", "--unroll-length", "5", "--num-evals", "3", "--no-progress"]


def _with_a_file(tmp_path, argv: list[str], expected: str) -> tuple[list[str], str]:
    """``argv`` and the expected message with ``{file}`` replaced by a file made in tmp_path."""
    afile = tmp_path / "afile"
    afile.write_text("")
    return [a.replace("{file}", str(afile)) for a in argv], expected.replace("{file}", str(afile))


@pytest.mark.parametrize("flags, names", [
    (["--learning-rate", "-1"], "PPOConfig.learning_rate=-1.0"),
    (["--discounting", "1.5"], "PPOConfig.discounting=1.5"),
    (["--entropy-cost", "-0.5"], "PPOConfig.entropy_cost=-0.5"),
    (["--eval-envs", "0"], "PPOConfig.num_eval_envs=0"),
    (["--hidden", "0", "0"], "PPOConfig.policy_hidden=(0, 0)"),
    (["--seeds", "99999999999999999999"], "ExperimentConfig.seed=99999999999999999999"),
    (["--goal", "\x01\x02"], "ExperimentConfig.goal="),
    (["--reward", "dense+zero", "--potential", "vlmrm", "--baseline-prompt", " "],
     "RewardZeroConfig.baseline_prompts=(' ',)"),
    (["--out", "{file}/sub"], "is a file, so no folder can be made there"),
    (["--compilation-cache", "{file}"], "--compilation-cache {file} is a file"),
])
def test_train_cli_bad_values_exit_2_in_one_line_before_writing(flags, names, tmp_path, capsys):
    flags, names = _with_a_file(tmp_path, flags, names)
    out = tmp_path / "out"
    argv = SMALL + (["--out", str(out)] if "--out" not in flags else []) + flags
    with pytest.raises(SystemExit) as e:
        train_cli.main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and names in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()  # nothing written


@pytest.mark.parametrize("argv, names", [
    (["--tasks", "push_cube", "--baseline-prompt", "no_such_task=a cube"],
     "'no_such_task' is not a task"),
    (["--tasks", "push_cube", "--baseline-prompt", "stack_cube=two cubes"],
     "'stack_cube' is not among --tasks"),
    (["--tasks", "push_cube", "--baseline-prompt", "push_cube=\x01"], "the sentence is empty"),
    (["--out", "{file}/report"], "is a file, so no folder can be made there"),
    (["--compilation-cache", "{file}"], "--compilation-cache {file} is a file"),
])
def test_completion_cli_refuses_bad_inputs_at_once(argv, names, tmp_path, capsys):
    argv, names = _with_a_file(tmp_path, argv, names)
    code = completion_cli.main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert names in err[0], err
