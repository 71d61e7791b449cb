"""open_drawer is not solved by chance: uniform random actions open it on <= 1 % of seeds.

ManiSkill's drawers do not coast: here the slide's damping stops a knocked drawer, so success
needs a grasp and a sustained pull. Reset states come from the task's own
(jitted, vmapped) reset; the episodes are stepped in CPU MuJoCo on the task's model with the
task's own pd_joint_delta_pos mapping, which is much faster than MJX on a CPU.
"""

import jax
import mujoco
import numpy as np
import pytest

from rzjax.tasks import make
from rzjax.tasks.open_drawer import MIN_OPEN_FRAC
from rzjax.tasks.panda import robot

SEEDS = 120
MAX_RANDOM_SUCCESS = 0.01


@pytest.fixture(scope="module")
def task():
    return make("open_drawer")


@pytest.fixture(scope="module")
def starts(task):
    """Initial (qpos, ctrl) of SEEDS episodes from the task's own reset (one compile)."""
    states = jax.jit(jax.vmap(task.reset))(jax.random.split(jax.random.PRNGKey(0), SEEDS))
    return np.asarray(states.pipeline_state.qpos), np.asarray(states.pipeline_state.ctrl)


def random_policy_success(task, starts, model=None, seed: int = 0) -> tuple[float, np.ndarray]:
    """(success rate, max opening fraction per episode) of uniform random actions from
    ``starts``, stepped on ``model`` (default: the task's own)."""
    qpos, ctrl0 = starts
    n = len(qpos)
    m = task.mj_model if model is None else model
    qidx = np.asarray(task.idx.qpos)
    target = MIN_OPEN_FRAC * task.config.drawer_travel
    rng = np.random.default_rng(seed)
    to_ctrl = jax.jit(robot.joint_delta_ctrl)
    wins, opening = 0, np.zeros(n)
    for i in range(n):
        d = mujoco.MjData(m)
        d.qpos[:], d.ctrl[:] = qpos[i], ctrl0[i]
        mujoco.mj_forward(m, d)
        won = False
        for _ in range(task.episode_length):
            d.ctrl[:] = np.asarray(to_ctrl(d.qpos[qidx], rng.uniform(-1, 1, task.action_size)))
            for _ in range(task.config.n_substeps):
                mujoco.mj_step(m, d)
            q, qd = d.qpos[task.drawer_qpos], d.qvel[task.drawer_dof]
            opening[i] = max(opening[i], q / target)
            won |= bool(q >= target and abs(qd) <= 0.1)
        wins += won
    return wins / n, opening


def test_random_actions_rarely_open_the_drawer(task, starts):
    rate, opening = random_policy_success(task, starts)
    assert rate <= MAX_RANDOM_SUCCESS, (rate, np.sort(opening)[-5:])
    assert np.median(opening) < 0.1  # knocks move it a little, never most of the way


def test_a_coasting_drawer_would_fail_the_check(task, starts):
    # the lightly damped slide of earlier versions coasted open by chance (the damping changes
    # no initial state, so the same starts are stepped on the loose model)
    loose = make("open_drawer", drawer_damping=1.0).mj_model
    rate, _ = random_policy_success(task, starts, model=loose)
    assert rate > MAX_RANDOM_SUCCESS
