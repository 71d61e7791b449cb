"""Success must be worth more than hovering next to it, under Brax PPO's own return targets.

Two scripted policies on the toy point mass, through Brax's training wrappers and the value
targets of Brax's PPO loss (``compute_gae`` with ``termination = (1 - discount)(1 - truncation)``,
V = 0, lambda = 1: the Monte-Carlo return PPO regresses its critic to): "reach the target and
stay" vs "hover 4 cm short of it". With rzjax's default (success does not end the episode) the
success path is worth more; with ``terminate_on_success=True`` (ManiSkill's termination without
its bootstrap) hovering wins, which is why PPO learned to hover.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.wrappers import training as brax_training
from brax.training.agents.ppo.losses import compute_gae

from rzjax import tasks
from rzjax.tasks.base import TaskConfig, episode_done
from rzjax.tasks.point_mass import PointMass

GAMMA = 0.8  # push_cube's discount
STEPS = 40


def _returns(terminate_on_success: bool, target_offset: float) -> float:
    """Discounted return target at t = 0 of a P-controller aimed at target + offset."""
    env = PointMass(physics="euler", terminate_on_success=terminate_on_success)
    venv = brax_training.wrap(env, episode_length=50)
    aim = jnp.asarray([0.3 - target_offset, 0.0])
    state = venv.reset(jax.random.split(jax.random.PRNGKey(0), 1))

    def body(s, _):
        a = jnp.clip(20.0 * (aim - s.pipeline_state.qpos[:, :2]), -1.0, 1.0)
        n = venv.step(s, a)
        return n, (n.reward, 1.0 - n.done, n.info["truncation"])

    _, (reward, discount, trunc) = jax.lax.scan(body, state, None, length=STEPS)
    termination = (1 - discount) * (1 - trunc)
    zeros = jnp.zeros_like(reward)
    vs, _ = compute_gae(truncation=trunc, termination=termination, rewards=reward,
                        values=zeros, bootstrap_value=zeros[0], lambda_=1.0, discount=GAMMA)
    return float(vs[0, 0])


def test_success_beats_hovering_by_default():
    succeed, hover = _returns(False, 0.0), _returns(False, 0.04)
    assert succeed > hover, (succeed, hover)


def test_terminating_on_success_makes_hovering_pay_more():
    succeed, hover = _returns(True, 0.0), _returns(True, 0.04)
    assert hover > succeed, (succeed, hover)


@pytest.mark.parametrize("flag", [False, True])
def test_episode_done_rule(flag):
    cfg = TaskConfig(terminate_on_success=flag)
    assert float(episode_done(cfg, 1.0, 0.0)) == float(flag)
    assert float(episode_done(cfg, 0.0, 1.0)) == 1.0  # fail always ends the episode
    assert float(episode_done(cfg, 0.0, 0.0)) == 0.0


def test_every_task_defaults_to_not_terminating_on_success():
    for name in tasks.names():
        assert tasks.default_config(name).terminate_on_success is False, name
    assert np.all([not tasks.default_config(n).terminate_on_success for n in tasks.names()])
