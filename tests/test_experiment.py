"""What one training run is: every name in one registry (envs, CLIP models, reward labels),
and ExperimentConfig takes the PPO settings of its own task."""

import pytest

from rzjax import clip, tasks
from rzjax.experiment import ExperimentConfig, experiment
from rzjax.ppo_config import PPOConfig
from rzjax.reward.config import DENSE_LABEL, ORACLE_LABEL, RewardZeroConfig, describe
from rzjax.tasks import names, ppo_config, registry
from rzjax.tasks.anymal_reach import AnymalReach
from rzjax.tasks.base import MjxTask
from rzjax.tasks.open_drawer import OpenDrawer
from rzjax.tasks.peg_insertion import PegInsertion
from rzjax.tasks.point_mass import PointMass, PointMassConfig
from rzjax.tasks.push_cube import PushCube
from rzjax.tasks.stack_cube import StackCube
from rzjax.train_cli import build_parser


@pytest.mark.parametrize("task", names())
def test_default_ppo_is_the_tasks_own(task):
    assert ExperimentConfig(task=task).ppo == ppo_config(task)
    assert experiment(task).ppo == ppo_config(task)


def test_anymal_reach_does_not_train_with_push_cubes_settings():
    ppo = ExperimentConfig(task="anymal_reach").ppo
    assert ppo != ppo_config("push_cube")
    assert (ppo.num_timesteps, ppo.unroll_length, ppo.discounting) == (25_000_000, 16, 0.99)


def test_a_task_without_tuned_settings_needs_an_explicit_ppo():
    with pytest.raises(ValueError, match="no PPO config for task 'my_env'.*pass ppo=PPOConfig"):
        ExperimentConfig(task="my_env")
    explicit = PPOConfig(num_timesteps=1000)
    assert ExperimentConfig(task="my_env", ppo=explicit).ppo is explicit
    with pytest.raises(TypeError, match="ExperimentConfig.ppo=.*must be None or a PPOConfig"):
        ExperimentConfig(task="push_cube", ppo={"num_timesteps": 10})


def _choices(parser, flag):
    return next(a.choices for a in parser._actions if flag in a.option_strings)


def test_one_table_of_env_names():
    """One table of imported classes: one names(), one builder, every env from its config."""
    classes = {"anymal_reach": AnymalReach, "open_drawer": OpenDrawer,
               "peg_insertion": PegInsertion, "point_mass": PointMass, "push_cube": PushCube,
               "stack_cube": StackCube}
    assert names() == registry.names() == sorted(classes)
    assert names(MjxTask) == sorted(set(classes) - {"point_mass"})  # the five with oracles
    for name, cls in classes.items():
        assert tasks.task_class(name) is cls
        config = tasks.default_config(name)
        assert type(config) is cls.config_class
        assert tasks.make_config(name) == config
    toy = tasks.make("point_mass")
    assert isinstance(toy, PointMass) and toy._physics == "euler"  # the fast CPU fixture
    assert toy.config == PointMassConfig(physics="euler") == tasks.default_config("point_mass")
    assert tasks.make("point_mass", physics="mjx")._physics == "mjx"
    assert tasks.make("point_mass", episode_length=7).episode_length == 7
    for bad in ({"bogus": 1}, {"physics": "rk4"}, {"episode_length": 0}):
        with pytest.raises(ValueError, match="bogus|physics='rk4'|episode_length=0"):
            tasks.make_config("point_mass", **bad)
    with pytest.raises(ValueError, match="unknown env 'nope'; valid: anymal_reach"):
        tasks.make("nope")
    parser = build_parser()
    assert _choices(parser, "--task") == names()
    assert _choices(parser, "--clip") == clip.model_names()


def test_the_toy_is_built_from_its_config_like_the_tasks():
    config = PointMassConfig(target=[0.1, -0.2], episode_length=9)
    assert config.target == (0.1, -0.2)  # normalised as it passes
    assert PointMass(config).config == config == PointMass(target=(0.1, -0.2),
                                                         episode_length=9).config
    assert PointMass(config).episode_length == 9
    with pytest.raises(ValueError, match="PointMassConfig.n_substeps=0: must be an int >= 1"):
        PointMass(n_substeps=0)


def test_one_table_of_clip_names():
    assert clip.model_names() == ("ViT-B-32", "ViT-B-16", "ViT-L-14", "tiny-random")
    fixture = clip.load("tiny-random")  # the labelled fixture itself, no download
    assert fixture.config == clip.tiny_random(0).config and fixture.config.random_fixture
    assert clip.describe(fixture.config).startswith(clip.RANDOM_FIXTURE_LABEL)
    with pytest.raises(ValueError, match="clip='tiny': must be one of 'ViT-B-32'"):
        ExperimentConfig(task="point_mass", clip="tiny")


def test_one_reward_model_label():
    assert describe(None) == DENSE_LABEL == "none (dense reward)"
    assert describe(RewardZeroConfig(potential="oracle")) == ORACLE_LABEL
    assert describe(RewardZeroConfig(potential="oracle"), "CLIP ViT-B-32") == ORACLE_LABEL
    assert (
        describe(RewardZeroConfig(), "CLIP ViT-B-32 (quick_gelu)") == "CLIP ViT-B-32 (quick_gelu)"
    )
    with pytest.raises(ValueError, match="pass its label"):
        describe(RewardZeroConfig())
