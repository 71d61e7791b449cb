"""The one rollout loop (rzjax.rollout): the evaluator and the videos run it, and an episode
is as long as the env says it is, never a guessed length."""

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rzjax import rollout, videos
from rzjax.evaluate import episode_stats, make_evaluator
from rzjax.experiment import ExperimentConfig
from rzjax.ppo_config import PPOConfig
from rzjax.tasks.point_mass import PointMass
from rzjax.validate import ConfigError


def _make_policy(gain, deterministic=True):
    """A proportional controller (obs: qpos, qvel, target) standing in for a PPO policy."""
    assert deterministic  # both consumers roll out the deterministic policy

    def policy(obs, key):
        return jnp.clip(gain * (obs[..., 4:6] - obs[..., :2]), -1.0, 1.0), {}

    return policy


def test_the_evaluator_and_the_videos_run_the_same_episodes():
    env = PointMass(physics="euler", episode_length=30)
    key, gain = jax.random.PRNGKey(3), jnp.float32(20.0)
    stats = make_evaluator(env, _make_policy, 3, rollout.episode_length(env))(gain, key)
    video = videos.make_rollout(env, _make_policy, env.render_fn(8, 8), 3)(gain, key)
    assert video.frames.shape == (31, 3, 8, 8, 3) and video.success.shape == (30, 3)
    assert float(np.asarray(stats["success_once"]).max()) == 1.0  # the controller gets there
    for name, value in episode_stats(video.success, video.reward).items():
        np.testing.assert_array_equal(np.asarray(value), np.asarray(stats[name]), err_msg=name)


def test_an_env_without_an_episode_length_is_refused_in_one_line():
    class MyEnv:  # a user's own env that never says how long its episodes are
        pass

    with pytest.raises(ConfigError, match=r"^MyEnv has no episode_length: give the env an "
                                          r"`episode_length` attribute or property") as e:
        rollout.episode_length(MyEnv())
    assert "\n" not in str(e.value)
    from rzjax.train import train

    config = ExperimentConfig(task="my_env", ppo=PPOConfig())
    with pytest.raises(ConfigError, match="^MyEnv has no episode_length"):
        train(config, env=MyEnv())  # refused before anything compiles, never 50 steps
    for bad in (0, 2.5, True, "50"):
        with pytest.raises(ConfigError, match=r"episode_length=.*: must be an int >= 1"):
            rollout.episode_length(SimpleNamespace(episode_length=bad))
    assert rollout.episode_length(PointMass(episode_length=7)) == 7
    assert rollout.episode_length(SimpleNamespace(episode_length=np.int64(30))) == 30
