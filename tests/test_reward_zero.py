"""RewardZero: one value for every wrap, Brax PPO evaluating on the env's own reward,
Playground-style states, and render-function resolution."""

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import State
from fake_embedder import FakeEmbedder
from flax import struct

from rzjax import brax_compat
from rzjax.reward import (
    RewardZero,
    RewardZeroConfig,
    RewardZeroEnv,
    UnshapedEval,
)
from rzjax.reward.config import ORACLE_LABEL
from rzjax.tasks.point_mass import PointMass

N = 4
# beta, tau and weight chosen so the shaped return is far from the env's own return.
SHAPED = RewardZeroConfig(resolution=16, beta=1.0, tau=0.0, weight=5.0)


@pytest.fixture(scope="module")
def toy():
    return PointMass(physics="euler"), FakeEmbedder(image_size=16)


def _layers(env):
    out = []
    while env is not None:
        out.append(type(env))
        env = getattr(env, "__dict__", {}).get("env")
    return out


def _ppo(env, seed=0, **kwargs):
    """A tiny real ``ppo.train`` run; returns every metrics dict progress_fn saw, merged."""
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo_train

    brax_compat.install()
    seen: dict[str, float] = {}
    nf = functools.partial(ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=(8,),
                           value_hidden_layer_sizes=(8,))
    ppo_train.train(
        env, num_timesteps=80, num_envs=8, batch_size=4, num_minibatches=2, unroll_length=5,
        num_updates_per_batch=1, num_evals=2, episode_length=5, network_factory=nf,
        num_eval_envs=4, log_training_metrics=True, training_metrics_steps=40, seed=seed,
        progress_fn=lambda step, m: seen.update({k: float(v) for k, v in m.items()}), **kwargs)
    return seen


def test_ppo_trains_shaped_and_evaluates_on_the_env_reward(toy):
    env, emb = toy
    rz = RewardZero.create(env, clip=emb, config=SHAPED)
    # The same value twice: first evaluating shaped (the flag), then as by default.
    shaped = _ppo(env, **rz.ppo_kwargs(env, shape_eval=True))
    m = _ppo(env, **rz.ppo_kwargs(env))

    for run in (shaped, m):  # training always sees the shaped reward
        assert "episode/reward/zero" in run
        np.testing.assert_allclose(
            run["episode/sum_reward"],
            run["episode/reward/env"] + 5.0 * run["episode/reward/zero"], rtol=1e-4)
        assert abs(run["episode/sum_reward"] - run["episode/reward/dist"]) > 0.5
    # Default: the eval return is the env's own (PointMass's reward is its reward/dist
    # metric), and no Reward-Zero layer ran in evaluation.
    np.testing.assert_allclose(m["eval/episode_reward"], m["eval/episode_reward/dist"],
                               rtol=1e-5)
    assert not any(k.startswith("eval/episode_reward/zero") for k in m)
    # shape_eval=True: the eval return is the shaped one (the check above can tell them apart).
    np.testing.assert_allclose(
        shaped["eval/episode_reward"],
        shaped["eval/episode_reward/env"] + 5.0 * shaped["eval/episode_reward/zero"], rtol=1e-4)
    assert abs(shaped["eval/episode_reward"] - shaped["eval/episode_reward/dist"]) > 0.5


def test_wrap_env_fn_shapes_all_but_the_marked_eval_env(toy):
    env, emb = toy
    rz = RewardZero.create(env, clip=emb, config=SHAPED)
    wrap = rz.wrap_env_fn()
    assert RewardZeroEnv in _layers(wrap(env, episode_length=3))
    plain = wrap(UnshapedEval(env), episode_length=3)
    assert RewardZeroEnv not in _layers(plain) and UnshapedEval not in _layers(plain)
    kw = rz.ppo_kwargs(UnshapedEval(env))
    assert isinstance(kw["eval_env"], UnshapedEval) and kw["eval_env"].env is env
    assert rz.ppo_kwargs(env, shape_eval=True)["eval_env"] is env
    keys = jax.random.split(jax.random.PRNGKey(0), N)
    s = jax.jit(plain.step)(jax.jit(plain.reset)(keys), jnp.ones((N, 2)))
    np.testing.assert_allclose(s.reward, s.metrics["reward/dist"])  # the env's own reward


def test_value_is_immutable_and_checks_its_pieces(toy):
    env, emb = toy
    rz = RewardZero.create(env, clip=emb, config=SHAPED)
    with pytest.raises(dataclasses.FrozenInstanceError):
        rz.config = RewardZeroConfig()
    assert rz.model_name == emb.name
    oracle = RewardZero.create(env, config=RewardZeroConfig(potential="oracle"))
    assert oracle.embedder is None and oracle.model_name == ORACLE_LABEL
    with pytest.raises(ValueError, match="CLIP"):
        RewardZero(RewardZeroConfig())
    with pytest.raises(ValueError, match="progress"):
        RewardZero(RewardZeroConfig(potential="oracle"))
    with pytest.raises(ValueError, match="progress"):
        RewardZero.create(object(), config=RewardZeroConfig(potential="oracle"))
    with pytest.raises(TypeError, match="RewardZeroConfig"):
        RewardZero.create(env, clip=emb, config={"beta": 0.1})
    with pytest.raises(ValueError, match="needs frames"):
        RewardZero.create(object(), clip=emb, goal="a dot")


def test_render_fn_options_read_from_the_signature(toy):
    _, emb = toy
    shadowless = RewardZeroConfig(resolution=16, shadows=False)

    class Plain:
        goal = "a dot"

        def render_fn(self, height, width):
            return lambda d: jnp.zeros((height, width, 3), jnp.uint8)

    class Buggy(Plain):
        def render_fn(self, height, width, options=None):
            raise TypeError("a bug inside the user's renderer")

    class Kwargs(Plain):
        def render_fn(self, height, width, **kwargs):
            self.got = kwargs
            return super().render_fn(height, width)

    with pytest.raises(ValueError, match="takes no options"):
        RewardZero.create(Plain(), clip=emb, config=shadowless)
    with pytest.raises(TypeError, match="a bug inside"):  # not reported as "no options"
        RewardZero.create(Buggy(), clip=emb, config=shadowless)
    env = Kwargs()
    RewardZero.create(env, clip=emb, config=shadowless)
    assert env.got["options"].shadows is False


# -- MuJoCo Playground-style env: State has `data`, not `pipeline_state` -------------------------


@struct.dataclass
class PlaygroundState:
    """The fields of mujoco_playground's State."""

    data: Any
    obs: Any
    reward: jax.Array
    done: jax.Array
    metrics: dict
    info: dict


class PlaygroundPointMass:
    """The toy point mass behind a Playground-style state (not a Brax Env subclass)."""

    goal = PointMass.goal

    def __init__(self):
        self._pm = PointMass(physics="euler")

    observation_size = property(lambda self: self._pm.observation_size)
    action_size = property(lambda self: self._pm.action_size)
    mj_model = property(lambda self: self._pm.mj_model)

    @staticmethod
    def _out(s: State) -> PlaygroundState:
        return PlaygroundState(s.pipeline_state, s.obs, s.reward, s.done, s.metrics, s.info)

    @staticmethod
    def _in(s: PlaygroundState) -> State:
        return State(s.data, s.obs, s.reward, s.done, s.metrics, s.info)

    def reset(self, rng):
        return self._out(self._pm.reset(rng))

    def step(self, state, action):
        return self._out(self._pm.step(self._in(state), action))

    def render_fn(self, height=32, width=32):
        return self._pm.render_fn(height, width)

    def progress(self, state):
        return self._pm.progress(self._in(state))


def _rollout(wenv, steps=5):
    state = jax.jit(wenv.reset)(jax.random.split(jax.random.PRNGKey(0), N))
    step = jax.jit(wenv.step)
    states = [state]
    for t in range(steps):
        state = step(state, jnp.sin(jnp.arange(2.0 * N).reshape(N, 2) + t))
        states.append(state)
    return states


@pytest.mark.parametrize("config", [SHAPED, RewardZeroConfig(potential="oracle", interval=2)],
                         ids=["clip_direct", "oracle"])
def test_playground_style_env_matches_the_brax_env(toy, config):
    env, emb = toy
    pg = PlaygroundPointMass()
    clip = emb if config.uses_clip else None
    brax_states = _rollout(RewardZero.create(env, clip=clip, config=config)
                           .wrap_for_training(env, episode_length=3))
    pg_states = _rollout(RewardZero.create(pg, clip=clip, config=config)
                         .wrap_for_training(pg, episode_length=3))
    for b, p in zip(brax_states, pg_states, strict=True):
        assert type(p) is PlaygroundState  # the state type is kept
        for key in ("reward/zero", "reward/env", "potential"):
            np.testing.assert_allclose(p.metrics[key], b.metrics[key], rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(p.reward, b.reward, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(p.data.qpos, b.pipeline_state.qpos, rtol=1e-6)
    # Step 3 ends the episode (length 3): the cached first data is swapped in.
    p3 = pg_states[3]
    assert np.all(np.asarray(p3.done) == 1)
    np.testing.assert_allclose(p3.data.qpos, p3.info["first_data"].qpos)


def test_playground_style_env_unshaped_eval_stack(toy):
    _, emb = toy
    pg = PlaygroundPointMass()
    rz = RewardZero.create(pg, clip=emb, config=SHAPED)
    plain = rz.wrap_env_fn()(UnshapedEval(pg), episode_length=3)
    states = _rollout(plain)
    assert all(type(s) is PlaygroundState for s in states)
    for s in states[1:]:
        np.testing.assert_allclose(s.reward, s.metrics["reward/dist"])
    np.testing.assert_allclose(states[3].data.qpos, states[3].info["first_data"].qpos)
