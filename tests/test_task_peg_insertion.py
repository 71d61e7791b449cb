"""PegInsertionSide task and its scripted oracle (CPU; one compiled vmapped rollout)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from task_checks import check_bad_inputs, check_config, mixed_rollout, rising

from rzjax.tasks import make
from rzjax.tasks.peg_insertion import box_walls, peg_terms, sample_geometry

ORACLE_SEEDS = (0, 1)
N_RANDOM, T = 2, 100
NAN_ACTION_STEP = 5  # the second random env gets a NaN action here


@pytest.fixture(scope="module")
def task():
    return make("peg_insertion")


@pytest.fixture(scope="module")
def rollout(task):
    """One jit(vmap) episode: the oracle on ORACLE_SEEDS, then random-action envs."""
    keys = jnp.stack([jax.random.PRNGKey(s) for s in ORACLE_SEEDS]
                     + [jax.random.PRNGKey(100 + i) for i in range(N_RANDOM)])
    return mixed_rollout(task, keys, len(ORACLE_SEEDS), T, nan_env=len(keys) - 1,
                         nan_step=NAN_ACTION_STEP,
                         first_extra=lambda s0: {"dense": s0.metrics["dense"]})


def test_spaces_and_constants(task):
    assert task.observation_size == 43
    assert task.action_size == 8
    assert task.episode_length == 100
    assert task.dt == pytest.approx(0.05)
    assert task.goal == "The peg is fully inserted into the hole"
    assert task.camera in [task.mj_model.camera(i).name for i in range(task.mj_model.ncam)]
    check_config("peg_insertion", {"episode_length": 100, "clearance": 0.003,
                                   "robot_init_qpos_noise": 0.02})
    assert task.mj_model.npair == 9  # pads-peg 2, peg-walls 4, peg-table 1, pads-table 2


def test_bad_inputs(task):
    check_bad_inputs("peg_insertion", task)
    with pytest.raises(ValueError, match="hole_offset"):
        make("peg_insertion", hole_offset=(0.2, 0.0))


def test_reset_distribution(task):
    init = jax.jit(jax.vmap(task.sample_init))(jax.random.split(jax.random.PRNGKey(3), 256))
    init = jax.tree.map(np.asarray, init)
    c = task.config
    peg, box = init["peg_pose"], init["box_pos"]
    assert np.all((peg[:, 0] >= -0.1) & (peg[:, 0] <= 0.1))
    assert np.all((peg[:, 1] >= -0.3) & (peg[:, 1] <= 0.0))
    assert np.allclose(peg[:, 2], c.peg_half_width)
    assert np.all(np.abs(init["peg_yaw"] - math.pi / 2) <= math.pi / 3 + 1e-6)
    assert np.all((box[:, 0] >= -0.05) & (box[:, 0] <= 0.05))
    assert np.all((box[:, 1] >= 0.2) & (box[:, 1] <= 0.4))
    assert np.allclose(box[:, 2], c.peg_half_length)
    assert np.all(np.abs(init["box_yaw"] - math.pi / 2) <= math.pi / 8 + 1e-6)
    q = init["robot_q"]
    rest = np.array([0, math.pi / 8, 0, -5 * math.pi / 8, 0, 3 * math.pi / 4, -math.pi / 4])
    assert np.abs(q[:, :7] - rest).max() < 0.12 and 0.01 < (q[:, :7] - rest).std() < 0.03
    assert np.allclose(q[:, 7:], 0.04)


def test_sample_geometry_ranges():
    for seed in range(20):
        g = sample_geometry(seed)
        length, r = g["peg_half_length"], g["peg_half_width"]
        assert 0.085 <= length <= 0.125 and 0.015 <= r <= 0.025
        assert all(abs(c) <= 0.5 * (length - r) for c in g["hole_offset"])
    make("peg_insertion", **sample_geometry(7))  # builds


def test_box_walls_leave_the_hole():
    length, r, cl, cy, cz = 0.1, 0.02, 0.003, 0.01, -0.02
    walls = box_walls(length, r, cl, cy, cz)
    hole = r + cl
    # inner faces of the +y/-y walls and +z/-z walls sit at the hole's edges
    assert walls[0][1][1] - walls[0][0][1] == pytest.approx(cy + hole)
    assert walls[1][1][1] + walls[1][0][1] == pytest.approx(cy - hole)
    assert walls[2][1][2] - walls[2][0][2] == pytest.approx(cz + hole)
    assert walls[3][1][2] + walls[3][0][2] == pytest.approx(cz - hole)
    for size, pos in walls:  # and the outer faces at +-L
        k = 1 if pos[1] != 0 else 2
        assert abs(pos[k]) + size[k] == pytest.approx(length)


def _terms(head_in_hole, grasped=True, peg_yaw=0.0, length=0.1, hole_r=0.023):
    """Terms for a peg aligned with an axis-aligned box at the origin, head at ``h``."""
    h = jnp.asarray(head_in_hole, jnp.float32)
    peg_quat = jnp.array([math.cos(peg_yaw / 2), 0, 0, math.sin(peg_yaw / 2)])
    peg_pos = h - jnp.array([length * math.cos(peg_yaw), length * math.sin(peg_yaw), 0.0])
    tcp = peg_pos - jnp.array([0.06, 0.0, 0.0])
    terms = peg_terms(tcp, peg_pos, peg_quat, jnp.zeros(3), jnp.array([1.0, 0, 0, 0]),
                      jnp.asarray(grasped), length, jnp.zeros(2), hole_r)
    np.testing.assert_allclose(terms.pop("head_in_hole"), h, atol=1e-6)
    return jax.tree.map(float, terms)


def test_success_thresholds():
    assert _terms([-0.014, 0.0, 0.0])["success"]
    assert _terms([0.05, 0.022, -0.022])["success"]  # no upper bound on x
    assert not _terms([-0.016, 0.0, 0.0])["success"]
    assert not _terms([0.0, 0.024, 0.0])["success"]
    assert not _terms([0.0, 0.0, -0.024])["success"]
    assert _terms([0.0, 0.0, 0.0])["dense"] == 10.0


def test_dense_reward_terms():
    t = _terms([-0.1, 0.0, 0.0])  # head at the entrance, aligned, grasped at the reach point
    assert t["reach"] == pytest.approx(1.0, abs=1e-5)
    assert t["pre_insert"] == pytest.approx(3.0, abs=1e-5)
    assert t["insert"] == pytest.approx(5 * (1 - math.tanh(0.5)), abs=1e-4)
    assert t["dense"] == pytest.approx(1 + 1 + 3 + 5 * (1 - math.tanh(0.5)), abs=1e-4)
    ungrasped = _terms([-0.1, 0.0, 0.0], grasped=False)
    assert ungrasped["pre_insert"] == 0.0 and ungrasped["insert"] == 0.0
    off_axis = _terms([-0.1, 0.02, 0.0])  # not pre-inserted -> no insertion term
    assert off_axis["insert"] == 0.0 and off_axis["pre_insert"] < 3.0


def test_random_actions_stay_finite(rollout):
    first, traj = rollout
    k = len(ORACLE_SEEDS)
    assert np.all(np.isfinite(traj["obs"])) and np.all(np.isfinite(traj["reward"]))
    assert traj["nan"][k:].max() == 0
    assert traj["bad_action"][-1, NAN_ACTION_STEP] == 1.0
    assert traj["bad_action"][:-1].max() == 0.0
    assert np.all((traj["progress"] >= 0) & (traj["progress"] <= 1))
    assert first["obs"].shape == (k + N_RANDOM, 43)
    for key in ("success", "fail", "nan", "dense", "reward/reach", "reward/grasp",
                "reward/pre_insert", "reward/insert"):
        assert key in first["metrics"]


def test_oracle_signals_rise(rollout):
    """Dense reward and progress rise along the oracle's grasp-carry-insert trajectory."""
    first, traj = rollout
    for i in range(len(ORACLE_SEEDS)):
        succ = traj["success"][i]
        end = int(np.argmax(succ > 0)) + 1 if succ.max() > 0 else T
        prog = np.concatenate([[first["progress"][i]], traj["progress"][i, :end]])
        dense = np.concatenate([[first["dense"][i]], traj["dense"][i, :end]])
        assert traj["nan"][i].max() == 0
        assert rising(prog, frac=0.5), np.round(prog, 2)
        assert dense.max() > 6.0, np.round(dense, 2)  # grasped and pre-inserted
        assert rising(dense[: int(np.argmax(dense)) + 1], frac=0.5), np.round(dense, 2)


def test_oracle_solves(rollout):
    """The oracle inserts the peg on at least one of the seeds. Its rate is 97/100 on a GPU, and
    which single episodes miss depends on the CPU's float rounding (seed 0 misses on one CPU and
    is solved on another), so one miss is allowed; the approach of every seed is checked above."""
    _, traj = rollout
    solved = [seed for i, seed in enumerate(ORACLE_SEEDS) if traj["success"][i].max() == 1.0]
    assert solved, f"the oracle solved none of seeds {ORACLE_SEEDS}"
