"""StackCube-v1 in MJX: API, ranges, NaN handling, thresholds on hand-placed states, oracle."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import task_checks as tc

import rzjax.tasks as tasks
from rzjax.tasks.panda import robot

SEEDS = (0, 1, 2, 3)


@pytest.fixture(scope="module")
def h():
    return tc.TaskHarness(tasks.make("stack_cube"), n=4)


@pytest.fixture(scope="module")
def evaluate(h):
    return jax.jit(lambda qpos, qvel: h.env.evaluate(qpos, qvel))


def test_api(h):
    tc.check_reset_and_step(h, obs_size=48)
    assert h.env.goal == "The red cube is stacked on the green cube"


def test_config():
    tc.check_config("stack_cube", {"episode_length": 50, "cube_half_size": 0.02})


def test_bad_inputs(h):
    tc.check_bad_inputs("stack_cube", h.env)


def test_reset_ranges(h):
    obs = np.asarray(h.reset(h.keys(7)).obs)
    a, b = obs[:, 25:32], obs[:, 32:39]
    for p in (a, b):
        assert np.all(np.abs(p[:, 0]) <= 0.2 + 1e-6) and np.all(np.abs(p[:, 1]) <= 0.3 + 1e-6)
        np.testing.assert_allclose(p[:, 2], 0.02, atol=1e-4)
        np.testing.assert_allclose(p[:, 4:6], 0.0, atol=1e-6)  # yaw only
    dist = np.linalg.norm(a[:, :2] - b[:, :2], axis=1)
    assert np.all(dist > 2 * (math.sqrt(2) * 0.02 + 0.001))
    np.testing.assert_allclose(obs[:, 39:42], a[:, :3] - obs[:, 18:21], atol=1e-5)
    assert abs(obs[0, 6] - (-math.pi / 4)) < 0.1  # panda_wristcam rest: joint 7 = -pi/4


def test_random_actions_and_nan(h):
    tc.check_random_rollout(h, steps=h.env.episode_length)
    tc.check_nan_action(h)


def test_success_thresholds(h, evaluate):
    env = h.env
    qpos = np.asarray(env.mj_model.qpos0, np.float32).copy()
    qpos[:9] = robot.REST_QPOS  # TCP far above the cubes: nothing grasped
    qvel = np.zeros(env.mj_model.nv, np.float32)

    def at(dx=0.0, dz=0.04, va=0.0):
        q, v = qpos.copy(), qvel.copy()
        q[env.qpos_b : env.qpos_b + 7] = [0.05, 0.1, 0.02, 1, 0, 0, 0]
        q[env.qpos_a : env.qpos_a + 7] = [0.05 + dx, 0.1, 0.02 + dz, 1, 0, 0, 0]
        v[env.dof_a] = va
        return evaluate(jnp.asarray(q), jnp.asarray(v))

    t = at()
    assert bool(t["on_b"]) and bool(t["success"]) and float(t["dense"]) == 8.0
    assert not bool(at(dx=0.034)["success"])
    assert bool(at(dx=0.03)["success"])
    assert not bool(at(dz=0.046)["success"])
    assert not bool(at(va=0.05)["success"])  # moving: not static
    assert not bool(t["grasped"])


def test_oracle(h):
    tc.check_oracle(h, SEEDS, min_rate=1.0)
