"""Scripted PushCube solver: go behind the cube, lower the closed gripper, push it to the centre.

The oracle state is the phase: 0 above the start of the push, 1 lowered behind the cube, 2 the
push toward the target's centre. A phase ends when the TCP is within its tolerance of its
target; the push phase runs to the end of the episode. Pure JAX through the task's own 8-D
pd_joint_delta_pos action (``panda.cartesian.cartesian_action`` with a downward TCP).
"""

from __future__ import annotations

import jax.numpy as jnp

from rzjax.tasks.base import Oracle
from rzjax.tasks.panda.cartesian import TOP_DOWN, cartesian_action

__all__ = ["oracle"]

PUSH_Z = 0.022  # TCP height while pushing: pads span z in [0.013, 0.031], below tipping height
PUSH_GRIPPER = -0.2  # fingers at 0.01 m: the two pads touch the cube face near both edges
# Push phase: TCP step limit (m) and drive-lag gain. Gain 2 because the lagging PD drives cover
# only about half of a commanded step, so at gain 1 the push runs out of the 50-step episode.
PUSH_MAX_DP = 0.015
PUSH_GAIN = 2.0


def oracle(task) -> Oracle:
    """The scripted solver of a ``PushCube`` task instance."""
    h = task.config.cube_half_size
    # TCP-to-cube-centre distance when the closed pads touch the cube's -x face.
    contact = h + float(task.mj_model.geom("left_pad").size[0])

    def init(state):
        return jnp.int32(0)

    def act(phase, state):
        data = state.pipeline_state
        cube = data.xpos[task.cube_body]
        goal = task.goal_pos(data)
        tcp = task.tcp_pos(data)
        behind = jnp.array([cube[0] - contact - 0.03, cube[1], PUSH_Z])
        targets = jnp.stack(
            [
                behind + jnp.array([0.0, 0.0, 0.06]),  # above the start of the push
                behind,  # lowered behind the cube
                jnp.array([goal[0] - contact + 0.002, goal[1], PUSH_Z]),  # to the centre
            ]
        )
        close = jnp.linalg.norm(targets[phase] - tcp) < jnp.array([0.02, 0.008, 0.0])[phase]
        phase = jnp.minimum(phase + close.astype(jnp.int32), 2)
        max_dp = jnp.array([0.05, 0.05, PUSH_MAX_DP])[phase]
        # gain 1 while lowering: no overshoot next to the table and cube
        gain = jnp.array([2.0, 1.0, PUSH_GAIN])[phase]
        action = cartesian_action(
            task,
            data,
            targets[phase],
            PUSH_GRIPPER,
            yaw=0.0,
            max_dp=max_dp,
            max_dr=0.06,
            gain=gain,
            **TOP_DOWN,
        )
        return action, phase

    return Oracle(init, act)
