"""OpenCabinetDrawer task (Panda, procedural cabinet) and its oracle (CPU; one compiled rollout)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from task_checks import check_bad_inputs, check_config, mixed_rollout, rising

from rzjax.tasks import make
from rzjax.tasks.open_drawer import drawer_terms, sample_geometry
from rzjax.tasks.open_drawer_oracle import DrawerOracleConfig
from rzjax.tasks.panda import robot

ORACLE_SEEDS = (0, 1)
N_RANDOM, T = 2, 100
NAN_ACTION_STEP = 5
# completion-sense keyframes need success well inside the episode (measured ~50-60 in MJX)
LATEST_FIRST_SUCCESS = 75


@pytest.fixture(scope="module")
def task():
    return make("open_drawer")


@pytest.fixture(scope="module")
def rollout(task):
    """One jit(vmap) episode: the oracle on ORACLE_SEEDS, then random-action envs."""
    keys = jnp.stack([jax.random.PRNGKey(s) for s in ORACLE_SEEDS]
                     + [jax.random.PRNGKey(100 + i) for i in range(N_RANDOM)])
    return mixed_rollout(
        task, keys, len(ORACLE_SEEDS), T, nan_env=len(keys) - 1, nan_step=NAN_ACTION_STEP,
        first_extra=lambda s0: {
            "dense": s0.metrics["dense"],
            "cabinet": s0.pipeline_state.qpos[task.cab_qpos:task.cab_qpos + 3]})


def test_spaces_and_constants(task):
    assert task.observation_size == 32
    assert task.action_size == 8
    assert task.episode_length == 100
    assert task.goal == "The cabinet drawer is fully open"
    assert task.camera in [task.mj_model.camera(i).name for i in range(task.mj_model.ncam)]
    check_config("open_drawer", {"episode_length": 100, "robot_init_qpos_noise": 0.02})
    m = task.mj_model
    j = m.joint("drawer_slide")
    assert j.range[0] == 0.0 and j.range[1] == pytest.approx(task.config.drawer_travel)
    assert m.npair == 4  # both pads against the handle and the drawer front


def test_bad_inputs(task):
    check_bad_inputs("open_drawer", task)
    with pytest.raises(ValueError, match="drawer_travel"):
        make("open_drawer", drawer_travel=0.9)


def test_reset_distribution(task):
    keys = jax.random.split(jax.random.PRNGKey(5), 256)
    pos, quat = jax.jit(jax.vmap(task.cabinet_pose))(keys)
    pos, quat = np.asarray(pos), np.asarray(quat)
    yaw = 2 * np.arctan2(quat[:, 3], quat[:, 0])
    assert np.all(np.abs(yaw) <= 0.1 * math.pi + 1e-6) and yaw.std() > 0.1
    handle_local = np.asarray(task.layout["handle"])
    c, s = np.cos(yaw), np.sin(yaw)
    hx = pos[:, 0] + c * handle_local[0] - s * handle_local[1]
    hy = pos[:, 1] + s * handle_local[0] + c * handle_local[1]
    dx = hx - robot.BASE_POS[0]
    assert np.all((dx >= 0.52 - 1e-5) & (dx <= 0.62 + 1e-5))
    assert np.all(np.abs(hy) <= 0.12 + 1e-5)
    assert np.allclose(pos[:, 2], 0.0, atol=1e-6)  # the cabinet stands on the floor


def test_sample_geometry_builds_valid_cabinets():
    for seed in range(20):
        g = sample_geometry(seed)
        depth, width, height = g["cabinet_size"]
        assert 0.35 <= depth <= 0.5 and 0.45 <= width <= 0.7 and 0.45 <= height <= 0.65
        assert 0.2 <= g["drawer_travel"] <= min(0.32, depth - 0.08)
    make("open_drawer", **sample_geometry(3))


def _terms(q, qdot=0.0, d=0.0, travel=0.25):
    tcp = jnp.array([d, 0.0, 0.0])
    return jax.tree.map(float, drawer_terms(tcp, jnp.zeros(3), jnp.float32(q),
                                            jnp.float32(qdot), travel))


def test_success_thresholds():
    travel = 0.25
    assert _terms(0.75 * travel + 1e-4)["success"]
    assert not _terms(0.75 * travel - 1e-3)["success"]
    assert not _terms(travel, qdot=0.11)["success"]
    assert _terms(travel, qdot=-0.09)["success"]
    assert _terms(travel)["dense"] == 5.0


def test_dense_reward_terms():
    closed = _terms(0.0, d=0.1)
    assert closed["reach"] == pytest.approx(1 - math.tanh(0.5), abs=1e-5)
    assert closed["open"] == 0.0
    half = _terms(0.5 * 0.75 * 0.25, d=0.3)  # moved: reach saturates at 2
    assert half["reach"] == 2.0 and half["open"] == pytest.approx(1.0, abs=1e-4)
    moving = _terms(0.25, qdot=0.5)  # open enough but not still: 2 + 3
    assert moving["dense"] == 5.0 and not moving["success"]


def test_random_actions_stay_finite(rollout):
    first, traj = rollout
    k = len(ORACLE_SEEDS)
    assert np.all(np.isfinite(traj["obs"])) and np.all(np.isfinite(traj["reward"]))
    assert traj["nan"][k:].max() == 0
    assert traj["bad_action"][-1, NAN_ACTION_STEP] == 1.0
    assert np.all((traj["progress"] >= 0) & (traj["progress"] <= 1))
    assert first["obs"].shape == (k + N_RANDOM, 32)
    for key in ("success", "fail", "nan", "dense", "reward/reach", "reward/open"):
        assert key in first["metrics"]


def test_seeds_give_different_cabinet_poses(rollout):
    first, _ = rollout
    cab = first["cabinet"]  # x, y, yaw of the carcass
    assert np.linalg.norm(cab[0, :2] - cab[1, :2]) > 0.02 or abs(cab[0, 2] - cab[1, 2]) > 0.05


def test_oracle_solves_and_signals_rise(rollout):
    first, traj = rollout
    for i, seed in enumerate(ORACLE_SEEDS):
        succ = traj["success"][i]
        assert succ.max() == 1.0, f"oracle failed on seed {seed}"
        end = int(np.argmax(succ > 0)) + 1
        assert end <= LATEST_FIRST_SUCCESS, f"seed {seed}: first success at step {end}"
        assert np.all(succ[end - 1:] == 1.0), f"seed {seed}: success not held to the end"
        prog = np.concatenate([[first["progress"][i]], traj["progress"][i, :end]])
        dense = np.concatenate([[first["dense"][i]], traj["dense"][i, :end]])
        assert rising(prog, frac=0.5), np.round(prog, 2)
        assert rising(dense, frac=0.5), np.round(dense, 2)
        assert dense[-1] == 5.0 and prog[-1] >= 0.75


def test_oracle_config_rejects_bad_values():
    with pytest.raises(ValueError, match="phase_limits"):
        DrawerOracleConfig(phase_limits=((40, 0.05),))
    with pytest.raises(ValueError, match="pull_fraction"):
        DrawerOracleConfig(pull_fraction=0.7)
    with pytest.raises(ValueError, match="tilt"):
        DrawerOracleConfig(tilt=2.0)
    with pytest.raises(ValueError, match="close_steps"):
        DrawerOracleConfig(close_steps=0)
