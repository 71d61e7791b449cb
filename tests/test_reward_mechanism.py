"""Mechanism check without CLIP: with Phi = task progress the reward rises along the oracle."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.wrappers import training as brax_training

from rzjax.reward import RewardZero, RewardZeroConfig, strip_reward_zero
from rzjax.tasks.point_mass import PointMass

N = 4


def _stateless(fn):
    """(init, act) of a policy without internal state."""
    return (lambda s: jnp.zeros(())), (lambda o, s: (fn(s), o))


def _oracle_rollout(env, policy, steps, config):
    """Wrapped (Vmap -> Episode -> RewardZero) rollout; returns per-step metrics [T, N]."""
    wenv = RewardZero.create(env, config=config).wrap(
        brax_training.EpisodeWrapper(brax_training.VmapWrapper(env), 10_000, 1))
    init, act = policy

    def run(keys):
        state = wenv.reset(keys)

        def body(carry, _):
            s, o = carry
            a, o = act(o, strip_reward_zero(s))
            s = wenv.step(s, a)
            return (s, o), (s.metrics["reward/zero"], s.metrics["potential"], s.reward)

        o0 = init(strip_reward_zero(state))
        return jax.lax.scan(body, (state, o0), None, length=steps)[1]

    return [np.asarray(x) for x in jax.jit(run)(jax.random.split(jax.random.PRNGKey(0), N))]


def _check_rises(env, act_fn, steps):
    cfg = RewardZeroConfig(potential="oracle", r_base="potential")
    r_zero, phi, _ = _oracle_rollout(env, act_fn, steps, cfg)
    assert phi[-1].mean() > phi[0].mean() + 0.3
    # the shaped reward tracks Phi: rank correlation with time along the trajectory
    t = np.arange(steps)
    for i in range(N):
        rho = np.corrcoef(np.argsort(np.argsort(r_zero[:, i])), t)[0, 1]
        assert rho > 0.8, (i, rho)
    # difference mode: total shaping along the oracle is positive (net progress) ...
    diff_cfg = RewardZeroConfig(potential="oracle", r_base="difference", beta=0.0)
    r_diff, phi_d, _ = _oracle_rollout(env, act_fn, steps, diff_cfg)
    np.testing.assert_allclose(r_diff.sum(0), phi_d[-1] - _phi0(env, diff_cfg), atol=1e-4)
    assert np.all(r_diff.sum(0) > 0.3)
    # ... and exceeds what a do-nothing policy gets
    idle = _stateless(lambda s: jnp.zeros((N, env.action_size)))
    r_idle, _, _ = _oracle_rollout(env, idle, steps, diff_cfg)
    assert np.all(r_diff.sum(0) > r_idle.sum(0) + 0.3)


def _phi0(env, cfg):
    wenv = RewardZero.create(env, config=cfg).wrap(brax_training.VmapWrapper(env))
    return np.asarray(jax.jit(wenv.reset)(jax.random.split(jax.random.PRNGKey(0), N))
                      .metrics["potential"])


def test_oracle_potential_rises_along_toy_oracle():
    env = PointMass(physics="euler")
    _check_rises(env, _stateless(jax.vmap(env.oracle_action)), steps=30)


@pytest.mark.slow
@pytest.mark.skipif(not os.environ.get("RZJAX_SLOW_TESTS"),
                    reason="push_cube's MJX step + oracle compile take ~10 min on CPU; "
                           "set RZJAX_SLOW_TESTS=1 (the toy test above checks the mechanism)")
def test_oracle_potential_rises_along_push_cube_oracle():
    from rzjax import tasks
    from rzjax.tasks.base import oracle

    env = tasks.make("push_cube")
    orc = oracle(env)
    policy = (jax.vmap(orc.init), jax.vmap(orc.act))
    _check_rises(env, policy, steps=env.episode_length)
