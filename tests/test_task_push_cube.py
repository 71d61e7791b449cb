"""PushCube-v1 in MJX: API, ranges, NaN handling, thresholds on hand-placed states, oracle."""

from __future__ import annotations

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
    return tc.TaskHarness(tasks.make("push_cube"), n=4)


@pytest.fixture(scope="module")
def evaluate(h):
    env = h.env
    return jax.jit(lambda qpos, goal: env.evaluate(qpos, mocap_pos=goal[None]))


def test_api(h):
    tc.check_reset_and_step(h, obs_size=35)
    assert h.env.goal == "The cube is at the target position"
    assert h.env.episode_length == 50 and h.env.action_size == 8


def test_config():
    tc.check_config(
        "push_cube",
        {
            "episode_length": 50,
            "cube_half_size": 0.02,
            "goal_radius": 0.1,
            "robot_init_qpos_noise": 0.02,
        },
    )


def test_bad_inputs(h):
    tc.check_bad_inputs("push_cube", h.env)


def test_reset_ranges(h):
    state = h.reset(h.keys(5))
    obs = np.asarray(state.obs)
    cube, goal = obs[:, 28:31], obs[:, 25:28]
    assert np.all(np.abs(cube[:, :2]) <= 0.1) and np.allclose(cube[:, 2], 0.02, atol=1e-4)
    np.testing.assert_allclose(goal[:, :2], cube[:, :2] + [0.2, 0.0], atol=1e-5)
    np.testing.assert_allclose(goal[:, 2], 0.001)
    np.testing.assert_allclose(obs[:, 7:9], 0.04)
    assert np.all(np.abs(obs[:, :7] - np.asarray(robot.REST_QPOS[:7])) < 0.1)
    np.testing.assert_allclose(obs[:, 9:18], 0.0, atol=1e-6)  # zero velocities
    assert np.all(np.asarray(state.metrics["success"]) == 0)


def test_random_actions_and_nan(h):
    tc.check_random_rollout(h, steps=h.env.episode_length)
    tc.check_nan_action(h)


def test_success_thresholds(h, evaluate):
    env = h.env
    qpos = np.asarray(env.mj_model.qpos0, np.float32).copy()
    qpos[:9] = robot.REST_QPOS
    goal = jnp.array([0.15, 0.0, 0.001])

    def at(dx, z=0.02):
        q = qpos.copy()
        q[env.cube_qpos : env.cube_qpos + 7] = [0.15 + dx, 0.0, z, 1, 0, 0, 0]
        return evaluate(jnp.asarray(q), goal)

    assert bool(at(0.09)["success"]) and float(at(0.09)["dense"]) == 4.0
    assert not bool(at(0.11)["success"])
    assert not bool(at(0.0, z=0.03)["success"])  # lifted above 0.025
    assert float(at(0.11)["dense"]) < 4.0


def test_oracle(h):
    out = tc.check_oracle(h, SEEDS, min_rate=1.0)
    assert np.all(out["progress"].max(axis=1) > 0.5)
