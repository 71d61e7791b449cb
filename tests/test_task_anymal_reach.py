"""AnymalC-Reach task and its scripted gait oracle (CPU; one compiled vmapped rollout)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from task_checks import mixed_rollout

from rzjax.tasks import anymal, make
from rzjax.tasks.anymal_reach import REWARD_TERMS, camera_sees, sample_goal

N_ORACLE, N_RANDOM, T = 3, 3, 200
NAN_ACTION_STEP = 5  # one random env gets a NaN action here


@pytest.fixture(scope="module")
def task():
    return make("anymal_reach")


@pytest.fixture(scope="module")
def rollout(task):
    """One jit(vmap) episode of T steps: envs 0..2 follow the oracle, 3..5 random actions."""
    keys = jax.random.split(jax.random.PRNGKey(7), N_ORACLE + N_RANDOM)
    first, traj = mixed_rollout(
        task, keys, N_ORACLE, T, nan_env=N_ORACLE, nan_step=NAN_ACTION_STEP, split_key=True,
        step_metrics=("success", "fail", "nan", "dense", "bad_action"),
        step_extra=lambda s: {"done": s.done, "qpos": s.pipeline_state.qpos,
                              **{k: s.metrics[k] for k in s.metrics if k.startswith("reward/")}},
        first_extra=lambda s0: {"goal": task.goal_xy(s0.pipeline_state)})
    return keys, first, traj


def _placed_data(task, x, y, z, goal=(2.5, 0.0)):
    """A hand-placed standing robot at rest (host kinematics, as mjx.Data)."""
    m = task.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = m.key("standing").qpos
    d.qpos[:3] = (x, y, z)
    d.mocap_pos[task.goal_mocap] = (goal[0], goal[1], 0.0)
    mujoco.mj_kinematics(m, d)
    return mjx.put_data(m, d)


def _placed(task, x, y, z, goal=(2.5, 0.0)):
    """Task terms of a hand-placed standing robot."""
    return task.terms(_placed_data(task, x, y, z, goal))


def test_model_and_spaces(task):
    m = task.mj_model
    assert task.action_size == 12 and task.observation_size == 35
    assert task.episode_length == 200 and task.dt == pytest.approx(0.05)
    assert task.config.n_substeps == 4 and m.opt.timestep == pytest.approx(0.0125)
    assert task.goal == "The quadruped robot is at the target position"
    assert m.camera(task.camera).id >= 0 and m.camera("base_camera").id >= 0
    assert m.body_subtreemass[m.body("base").id] == pytest.approx(52.13, abs=0.05)
    pulled = np.sum(m.body_mass * (1.0 - m.body_gravcomp))
    assert pulled == pytest.approx(anymal.BASE_GRAVITY_MASS, rel=1e-4)
    for j, name in enumerate(anymal.JOINTS):
        assert m.actuator(j).name == name
        lo, hi = anymal.JOINT_RANGES[name]
        assert tuple(m.jnt_range[m.joint(name).id]) == pytest.approx((lo, hi))
    assert np.allclose(m.actuator_gainprm[:, 0], 80.0)
    assert np.allclose(m.actuator_biasprm[:, 2], -2.0)
    collide = [m.geom(i).name for i in range(m.ngeom) if m.geom_contype[i] or m.geom_conaffinity[i]]
    assert sorted(collide) == sorted([*anymal.FEET, "ground"])
    # The human render camera sees the start pose and every corner of the goal region.
    pts = np.array([[x, y, z] for x in (-0.6, 0.6, 2.0, 3.2) for y in (-0.4, 0.4) for z in (0, .6)]
                   + [[x, y, 0.0] for x in (2.0, 3.0) for y in (-1.0, 1.0)])  # fmt: skip
    assert camera_sees(task, pts).all()


def test_bad_input_raises(task):
    state = jax.eval_shape(task.reset, jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match="action must have shape"):
        jax.eval_shape(task.step, state, jnp.zeros(11))
    with pytest.raises(ValueError, match="reward_mode"):
        make("anymal_reach", reward_mode="shaped")
    with pytest.raises(ValueError, match="unknown override"):
        make("anymal_reach", goal_range=(0, 1))


def test_goal_sampling_ranges(task, rollout):
    goals = np.asarray(jax.vmap(lambda k: sample_goal(k, task.config))(
        jax.random.split(jax.random.PRNGKey(0), 2000)))  # fmt: skip
    assert goals[:, 0].min() >= 2.0 and goals[:, 0].max() <= 3.0
    assert goals[:, 1].min() >= -1.0 and goals[:, 1].max() <= 1.0
    assert goals[:, 0].std() > 0.25 and goals[:, 1].std() > 0.5  # spread over the ranges
    keys, first, _ = rollout
    k_reset = jax.vmap(lambda k: jax.random.split(k)[0])(keys)
    expect = np.asarray(jax.vmap(lambda k: sample_goal(k, task.config))(k_reset))
    np.testing.assert_allclose(first["goal"], expect, rtol=1e-6)


def test_reset_state(task, rollout):
    _, first, _ = rollout
    obs = first["obs"]
    assert obs.shape == (N_ORACLE + N_RANDOM, 35) and obs.dtype == np.float32
    np.testing.assert_allclose(obs[:, :12], np.broadcast_to(anymal.STANDING_QPOS, (6, 12)),
                               atol=1e-6)  # fmt: skip
    np.testing.assert_allclose(obs[:, 12:30], 0.0, atol=1e-6)  # joint + root velocities, success
    np.testing.assert_allclose(obs[:, 31:33], first["goal"], atol=1e-6)
    np.testing.assert_allclose(obs[:, 33:35], first["goal"], atol=1e-6)  # base starts at xy 0
    for key in ("success", "fail", "nan", *(f"reward/{t}" for t in REWARD_TERMS)):
        assert key in first["metrics"]
    np.testing.assert_allclose(first["progress"], 0.0, atol=1e-6)


def test_random_actions_stay_finite(rollout):
    _, _, traj = rollout
    r = slice(N_ORACLE, None)
    assert traj["obs"][r].shape == (N_RANDOM, T, 35)
    assert np.isfinite(traj["obs"][r]).all() and np.isfinite(traj["reward"][r]).all()
    assert traj["nan"][r].max() == 0.0
    bad = traj["bad_action"][N_ORACLE]
    assert bad[NAN_ACTION_STEP] == 1.0 and bad.sum() == 1.0  # flagged, then zeroed
    assert np.all(traj["reward"][r] <= 1.0 + 1e-6)  # normalized dense: at most 3 / 3


def test_oracle_reaches_the_goal(rollout):
    _, first, traj = rollout
    for i in range(N_ORACLE):
        succ = traj["success"][i]
        assert succ.any(), f"oracle env {i} never reached the goal"
        t = int(np.argmax(succ))
        assert t < 150 and traj["fail"][i, : t + 1].max() == 0.0
        # success does not end the episode (TaskConfig.terminate_on_success is False)
        assert traj["done"][i, t] == 0.0 and traj["obs"][i, t, 30] == 1.0  # reached_goal
        base = traj["qpos"][i, t, :2]
        assert np.linalg.norm(first["goal"][i] - base) < 0.35
        # Progress and dense reward rise along the walk.
        prog = traj["progress"][i, : t + 1]
        assert prog[-1] > 0.85 and prog[: t // 2].mean() < prog[t // 2:].mean()
        assert np.all(np.diff(prog[::20]) > -0.05)
        dense = traj["dense"][i, : t + 1]
        assert dense[-10:].mean() > dense[:10].mean() + 0.5
        assert traj["reward/reach"][i, t] > 2.0 * (1 - np.tanh(0.35)) - 1e-5


def test_success_and_fail_on_placed_states(task):
    at_goal = _placed(task, 2.5, 0.0, anymal.STANDING_HEIGHT)
    assert bool(at_goal["success"]) and not bool(at_goal["fail"])
    assert float(at_goal["dense"]) == pytest.approx(3.0, abs=1e-5)  # reach 2, no penalties
    near = _placed(task, 2.5 - 0.34, 0.0, anymal.STANDING_HEIGHT)
    far = _placed(task, 2.5, 0.36, anymal.STANDING_HEIGHT)
    assert bool(near["success"]) and not bool(far["success"])
    on_floor = _placed(task, 2.5, 0.0, 0.05)
    assert bool(on_floor["fail"]) and not bool(on_floor["success"])
    assert float(on_floor["dense"]) == 0.0
    standing = _placed(task, 0.0, 0.0, anymal.STANDING_HEIGHT)
    assert not bool(standing["fail"]) and float(standing["knee_contact"]) == 0.0
    # Lower the standing robot until only the knees reach the ground.
    data = _placed_data(task, 0.0, 0.0, anymal.STANDING_HEIGHT)
    base_low = float(jnp.min(task.lowest_points(data, "base")))
    knee_low = float(jnp.min(task.lowest_points(data, "knee")))
    assert base_low > knee_low + 0.02
    kneel = _placed(task, 0.0, 0.0, anymal.STANDING_HEIGHT - knee_low - 0.01)
    assert float(kneel["knee_contact"]) == -1.0 and not bool(kneel["fail"])


def test_nan_physics_ends_the_episode(task):
    data = _placed_data(task, 0.0, 0.0, anymal.STANDING_HEIGHT)
    data = data.replace(qpos=data.qpos.at[0].set(jnp.nan))
    state = task._state(data, task.terms(data), {}, {"initial_distance": 2.5}, jnp.float32(0.0))
    assert float(state.done) == 1.0 and float(state.metrics["nan"]) == 1.0
    assert float(state.reward) == 0.0 and np.isfinite(np.asarray(state.obs)).all()


def test_cached_model_needs_no_package(task, monkeypatch):
    from rzjax.tasks import cache

    def missing():
        raise FileNotFoundError("example-robot-data is not installed")

    monkeypatch.setattr(cache, "example_robot_data_dir", missing)
    m = mujoco.MjModel.from_xml_string(anymal.anymal_xml())  # served from the cache
    assert m.nu == 12 and m.ngeom == task.mj_model.ngeom - 2  # task adds ground + goal
