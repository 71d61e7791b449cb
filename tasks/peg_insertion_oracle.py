"""Scripted PegInsertionSide solver: grasp the peg, carry it in front of the hole, push it in.

Pure JAX through the task's own 8-D pd_joint_delta_pos action. A phase counter in the oracle
state walks through: 0 above the grasp point (turning and descending together), 1 descend,
2 close, 3 lift straight up, 4 align the peg with the hole in front of the entrance, 5 insert.
Phases 4-5 servo the *peg*: the hand turns by the rotation taking the measured peg frame onto
the hole frame (axis and roll), and the TCP moves by the measured error of the peg's head plus
an integral term, so slip in the hand and the arm's steady droop are corrected every step.
The hand's yaw rate (each joint makes ~0.04 rad a step under its lagging PD drive) is what
bounds the episode, so every phase overlaps turning with moving where that is safe.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax import math as bm

from rzjax.tasks.base import Oracle
from rzjax.tasks.panda.cartesian import cartesian_action
from rzjax.tasks.panda.pose import mat_to_rotvec

GRASP_OFFSET = 0.01  # grasp this far from the peg centre toward the tail
PRE_GRASP_HEIGHT = 0.05
STANDOFF = 0.025  # head stops this far before the entrance while aligning
PUSH_STEP = 0.02  # metres of insertion commanded per step (the lagging PD drives make ~half)
LIFT_CLEAR = 0.015  # lift the peg this high before turning it: a twist on the table ejects it
KI = 0.4  # integral gain on the head's lateral error: the P servo alone settles ~2 mm off
GRIP_CLOSED = -0.3  # finger target 7.5 mm: a gentler squeeze, which MJX contacts hold
# (max steps, max TCP metres per step) of each phase
PHASE_LIMITS = ((25, 0.05), (10, 0.04), (4, 0.02), (5, 0.03), (40, 0.05), (60, 0.03))
INSERT_MAX_ACTION = 0.5  # largest arm action while inserting (insertion needs ~0.3)
MAX_DR = 0.5  # commanded turn per step: asks several joints to share the yaw (each lags its PD)


def _top_down(peg_mat: jax.Array, cur_mat: jax.Array) -> jax.Array:
    """TCP frame pointing down with the closing axis across the peg (nearest of two signs)."""
    y = peg_mat[:, 1] * jnp.where(peg_mat[:, 1] @ cur_mat[:, 1] < 0, -1.0, 1.0)
    y = y.at[2].set(0.0)
    y = y / jnp.linalg.norm(y)
    z = jnp.array([0.0, 0.0, -1.0])
    return jnp.stack([jnp.cross(y, z), y, z], axis=1)


def oracle(task) -> Oracle:
    """The scripted solver of a ``PegInsertion`` task instance."""
    cfg = task.config
    length = cfg.peg_half_length
    hole_off = jnp.concatenate([jnp.zeros(1), jnp.asarray(cfg.hole_offset, jnp.float32)])

    def init(state):
        return {"phase": jnp.int32(0), "t": jnp.int32(0), "i": jnp.zeros(2)}

    def act(ostate, state):
        data = state.pipeline_state
        p = task.poses(data)
        tcp_pos = p["tcp_pos"]
        tcp_mat = data.site_xmat[task.idx.tcp_site].reshape(3, 3)
        peg_mat = bm.quat_to_3x3(p["peg_quat"])
        box_mat = bm.quat_to_3x3(p["box_quat"])
        hole = p["box_pos"] + box_mat @ hole_off
        x_box = box_mat[:, 0]
        phase, t = ostate["phase"], ostate["t"]

        grasp = p["peg_pos"] - GRASP_OFFSET * peg_mat[:, 0]
        grasp_mat = _top_down(peg_mat, tcp_mat)
        grasp_rot = jnp.linalg.norm(mat_to_rotvec(grasp_mat @ tcp_mat.T))
        # Descend while still turning (the open fingers clear the peg by 2 cm a side): the
        # hover height shrinks with the remaining turn and sideways distance instead of waiting
        # for both to vanish, but keeps the pads 1.5 cm above the peg's top face until phase 1.
        xy_err = jnp.linalg.norm((grasp - tcp_pos)[:2])
        hover = grasp.at[2].add(jnp.clip(0.1 * grasp_rot + 2.0 * xy_err,
                                         cfg.peg_half_width + 0.015, PRE_GRASP_HEIGHT))

        # Carrying: the hand turns by the rotation that takes the peg's measured frame onto the
        # hole's (yaw, the tilt the compliant grasp picks up, and roll: a square peg rolled by
        # more than ~6 degrees has corners wider than the 3 mm clearance), so slip in the hand
        # is corrected every step. Of the four rolls that fit the square, take the nearest.
        rolls = jnp.stack([box_mat[:, 2], box_mat[:, 1], -box_mat[:, 2], -box_mat[:, 1]])
        z_goal = rolls[jnp.argmax(rolls @ peg_mat[:, 2])]
        goal_mat = jnp.stack([x_box, jnp.cross(z_goal, x_box), z_goal], axis=1)
        carry_rot = goal_mat @ peg_mat.T
        axis_err = jnp.linalg.norm(mat_to_rotvec(carry_rot))
        carry_mat = carry_rot @ tcp_mat
        head = p["peg_pos"] + length * peg_mat[:, 0]
        # Straight up, hand orientation held, until the peg's ends clear the table.
        lift_pos = tcp_pos.at[2].add(LIFT_CLEAR + 0.01)
        pre_head = hole - (length + STANDOFF) * x_box
        align_pos = tcp_pos + (pre_head - head)
        # Insert: advance along the hole axis while the head is centred on it, correcting
        # sideways every step with P + I on the head's error (the load on the arm's P-drives
        # leaves a steady offset of 1-3 mm that P alone never removes, and the hole leaves 3 mm).
        e = box_mat.T @ (hole - head)
        lat = jnp.linalg.norm(e[1:])
        inside = e[0] < length - 0.01  # the walls guide the head once it is 1 cm in
        # Inside, the walls hold the head: integrating there only winds up a push into a wall.
        step_i = jnp.where(inside, 0.0, e[1:])
        integ = jnp.where(phase >= 4, jnp.clip(ostate["i"] + step_i, -0.01, 0.01), 0.0)
        centred = jnp.clip((0.003 - lat) / 0.0015, 0.0, 1.0)
        far = e[0] > length + 0.01  # a centimetre or more before the entrance
        push = jnp.where(inside, 1.25 * PUSH_STEP,
                         jnp.where(far, 2.0, 1.0) * PUSH_STEP * centred)
        corr = jnp.concatenate([jnp.minimum(e[0], push)[None], e[1:] + KI * integ])
        insert_pos = tcp_pos + box_mat @ corr
        align_pos = align_pos + box_mat @ jnp.concatenate([jnp.zeros(1), KI * integ])

        targets_pos = jnp.stack([hover, grasp, grasp, lift_pos, align_pos, insert_pos])
        targets_mat = jnp.stack([grasp_mat, grasp_mat, grasp_mat, tcp_mat, carry_mat,
                                 carry_mat])
        # Close over three steps: slamming the pads at full PD speed can eject the peg in MJX.
        ramp = jnp.maximum(1.0 - 0.65 * t, GRIP_CLOSED)
        grip = jnp.where(phase > 2, GRIP_CLOSED, jnp.where(phase == 2, ramp, 1.0))
        max_dp = jnp.asarray([lim[1] for lim in PHASE_LIMITS])[phase]
        action = cartesian_action(task, data, targets_pos[phase], grip,
                                  target_mat=targets_mat[phase], max_dp=max_dp, max_dr=MAX_DR)
        # While inserting, a large joint step means the IK is fighting the walls or nearing a
        # singularity; capping it keeps a wrench from launching the peg out of the grasp.
        cap = jnp.where(phase == 5, INSERT_MAX_ACTION, 1.0)
        arm = action[:7] / jnp.maximum(1.0, jnp.max(jnp.abs(action[:7])) / cap)
        action = action.at[:7].set(arm)

        # Phase transitions from measured errors, with per-phase time limits.
        err = jnp.linalg.norm(targets_pos[phase] - tcp_pos)
        h_pre = box_mat.T @ (head - pre_head)
        done = jnp.stack([
            (err < 0.02) & (grasp_rot < 0.3),
            (err < 0.006) & (grasp_rot < 0.1),
            t >= 3,
            p["peg_pos"][2] > cfg.peg_half_width + LIFT_CLEAR,
            (jnp.linalg.norm(h_pre) < 0.005) & (axis_err < 0.03),
            jnp.array(False),
        ])[phase]
        limit = jnp.asarray([lim[0] for lim in PHASE_LIMITS])[phase]
        advance = (done | (t >= limit)) & (phase < 5)
        new = {"phase": jnp.where(advance, phase + 1, phase),
               "t": jnp.where(advance, 0, t + 1).astype(jnp.int32),
               "i": integ}
        return action, new

    return Oracle(init, act)
