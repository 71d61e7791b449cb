"""Scripted StackCube solver: grasp A, lift, carry over B, lower, release, retreat (pure JAX).

The oracle state is ``(phase, steps_in_phase, grasp_yaw)``. Each phase has a TCP target and a
gripper command; a phase ends when the TCP is within its tolerance (or, for the gripper
phases, after a fixed number of steps). While carrying, the TCP target is shifted by A's
offset from its own target, so a grasp that slipped a few millimetres still lands A on B.
"""

from __future__ import annotations

import jax.numpy as jnp

from rzjax.tasks.base import Oracle
from rzjax.tasks.panda.cartesian import TOP_DOWN, cartesian_action, tcp_yaw
from rzjax.tasks.panda.pose import wrap_yaw_quarter

OPEN = 1.0
CLOSE = -0.5  # finger target 0.0025 m: ~12 N squeeze, less stored contact energy at release
HOVER = 0.05  # TCP height above A before descending
CARRY_Z = 0.085  # carry height of A's centre (its bottom 2.5 cm above B's top)
CLOSE_STEPS, RELEASE_STEPS = 3, 2
PLACE_GAP = 0.005  # A is released this far above B's top
YAW_TOL = 0.05  # rad of finger-to-face misalignment accepted before closing

# phase: 0 above A, 1 down to A, 2 close, 3 lift, 4 over B, 5 lower, 6 release, 7 retreat
_TOL = (0.015, 0.006, 0.0, 0.03, 0.012, 0.004, 0.0, 0.0)
_HOLD = (0, 0, CLOSE_STEPS, 0, 0, 0, RELEASE_STEPS, 0)
_GRIP = (OPEN, OPEN, CLOSE, CLOSE, CLOSE, CLOSE, OPEN, OPEN)
_SPEED = (0.05, 0.03, 0.02, 0.04, 0.05, 0.03, 0.02, 0.04)
_GAIN = (2.0, 1.0, 1.0, 2.0, 2.0, 1.0, 1.0, 2.0)  # 1 where overshoot would hit something

__all__ = ["oracle"]


def _quat_yaw(q):
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def oracle(task) -> Oracle:
    """The scripted solver of a ``StackCube`` task instance."""
    h = task.config.cube_half_size
    tol, hold = jnp.asarray(_TOL), jnp.asarray(_HOLD)
    grip, speed, gain = jnp.asarray(_GRIP), jnp.asarray(_SPEED), jnp.asarray(_GAIN)

    def init(state):
        return (jnp.int32(0), jnp.int32(0), tcp_yaw(task, state.pipeline_state))

    def act(ostate, state):
        phase, count, yaw = ostate
        data = state.pipeline_state
        tcp = task.tcp_pos(data)
        pa, pb = data.xpos[task.body_a], data.xpos[task.body_b]
        # Before the grasp, track the nearest face-aligned yaw of cube A.
        cur_yaw = tcp_yaw(task, data)
        a_yaw = _quat_yaw(data.xquat[task.body_a])
        yaw = jnp.where(phase <= 1, cur_yaw + wrap_yaw_quarter(a_yaw - cur_yaw), yaw)
        shift = tcp - pa  # TCP relative to A, used once A is in the hand
        over_b = pb
        targets = jnp.stack(
            [
                pa + jnp.array([0.0, 0.0, HOVER]),
                pa,
                tcp,
                jnp.array([pa[0], pa[1], CARRY_Z]) + shift,
                jnp.array([over_b[0], over_b[1], CARRY_Z]) + shift,
                over_b + jnp.array([0.0, 0.0, 2 * h + PLACE_GAP]) + shift,
                tcp,
                tcp + jnp.array([0.0, 0.0, 0.08]),
            ]
        )
        reached = jnp.linalg.norm(targets[phase] - tcp) < tol[phase]
        # close only once the fingers are square to A's faces
        aligned = jnp.abs(wrap_yaw_quarter(a_yaw - cur_yaw)) < YAW_TOL
        reached = reached & ((phase != 1) | aligned)
        done = jnp.where(hold[phase] > 0, count + 1 >= hold[phase], reached)
        done = done & (phase < 7)
        phase = phase + done.astype(jnp.int32)
        count = jnp.where(done, 0, count + 1)
        action = cartesian_action(
            task,
            data,
            targets[phase],
            grip[phase],
            yaw=yaw,
            max_dp=speed[phase],
            max_dr=0.15,
            gain=gain[phase],
            **TOP_DOWN,
        )
        return action, (phase, count, yaw)

    return Oracle(init, act)
