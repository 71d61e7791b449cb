"""Scripted PegInsertionSide solver: grasp the peg, carry it in front of the hole, push it in.

Pure JAX through the task's own 8-D pd_joint_delta_pos action. A phase counter in the oracle
state walks through: 0 above the grasp point, 1 descend, 2 close, 3 lift, 4 align the peg with
the hole axis in front of the entrance, 5 insert. Phases 3-5 servo the *peg*: the hand turns by
the rotation taking the measured peg axis onto the hole axis, and the TCP moves by the measured
error of the peg's head, so slip in the hand is corrected every step.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax import math as bm

from rzjax.tasks.base import Oracle
from rzjax.tasks.oracle_utils import mat_to_rotvec, pose_step_action, rotvec_to_mat

GRASP_OFFSET = 0.01  # grasp this far from the peg centre toward the tail
PRE_GRASP_HEIGHT = 0.05
STANDOFF = 0.025  # head stops this far before the entrance while aligning
SAG_BIAS = 0.001  # aim the head this high: each push makes the held peg droop ~1 mm
PUSH_STEP = 0.012  # metres of insertion per step
GRIP_CLOSED = -0.3  # finger target 7.5 mm: a gentler squeeze, which MJX contacts hold
# (max steps, max TCP metres per step) of each phase
PHASE_LIMITS = ((25, 0.05), (10, 0.04), (6, 0.02), (3, 0.03), (30, 0.05), (60, 0.03))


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
        return {"phase": jnp.int32(0), "t": jnp.int32(0)}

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

        # Carrying: the hand turns by the rotation that takes the peg's measured axis onto the
        # hole axis (yaw and the tilt the compliant grasp picks up); the TCP moves by the error
        # of a peg point (the head once aligning), so slip in the hand is corrected every step.
        cross = jnp.cross(peg_mat[:, 0], x_box)
        sin_a = jnp.sqrt(jnp.sum(cross * cross) + 1e-12)
        axis_err = jnp.arctan2(sin_a, peg_mat[:, 0] @ x_box)
        carry_mat = rotvec_to_mat(cross / sin_a * axis_err) @ tcp_mat
        head = p["peg_pos"] + length * peg_mat[:, 0]
        lift_pos = tcp_pos.at[2].add(jnp.maximum(hole[2] - p["peg_pos"][2], 0.0))
        pre_head = hole - (length + STANDOFF) * x_box
        align_pos = tcp_pos + (pre_head - head)
        # Advance along the hole axis at full speed while the head is centred on it (within
        # 1.5 mm, none past 2.5 mm), correcting sideways every step, so the head never strikes
        # the box face; pushing harder than PUSH_STEP makes the grasp slip or eject the peg.
        e = box_mat.T @ (hole - head)
        e = e.at[2].add(SAG_BIAS)
        lat = jnp.linalg.norm(e[1:])
        centred = jnp.clip((0.0025 - lat) / 0.001, 0.0, 1.0)
        inside = e[0] < length - 0.01  # the walls guide the head once it is 1 cm in
        far = e[0] > length + 0.01  # a centimetre or more before the entrance
        push = jnp.where(inside, 1.25 * PUSH_STEP,
                         jnp.where(far, 2.0, 1.0) * PUSH_STEP * centred)
        insert_pos = tcp_pos + box_mat @ e.at[0].set(jnp.minimum(e[0], push))

        targets_pos = jnp.stack([grasp + jnp.array([0, 0, PRE_GRASP_HEIGHT]), grasp, grasp,
                                 lift_pos, align_pos, insert_pos])
        targets_mat = jnp.stack([grasp_mat, grasp_mat, grasp_mat, carry_mat, carry_mat,
                                 carry_mat])
        # Close over four steps: slamming the pads at full PD speed can eject the peg in MJX.
        ramp = jnp.maximum(1.0 - 0.5 * t, GRIP_CLOSED)
        grip = jnp.where(phase > 2, GRIP_CLOSED, jnp.where(phase == 2, ramp, 1.0))
        max_dp = jnp.asarray([lim[1] for lim in PHASE_LIMITS])[phase]
        action = pose_step_action(task.mjx_model, data, task.idx, targets_pos[phase],
                                  targets_mat[phase], grip, max_dp=max_dp, max_dr=0.3)

        # Phase transitions from measured errors, with per-phase time limits.
        err = jnp.linalg.norm(targets_pos[phase] - tcp_pos)
        rot_err = jnp.linalg.norm(mat_to_rotvec(targets_mat[phase] @ tcp_mat.T))
        h_pre = box_mat.T @ (head - pre_head)
        done = jnp.stack([
            (err < 0.03) & (rot_err < 0.15),
            err < 0.006,
            t >= 5,
            p["peg_pos"][2] > hole[2] - 0.02,
            (jnp.linalg.norm(h_pre) < 0.005) & (axis_err < 0.03),
            jnp.array(False),
        ])[phase]
        limit = jnp.asarray([lim[0] for lim in PHASE_LIMITS])[phase]
        advance = (done | (t >= limit)) & (phase < 5)
        new = {"phase": jnp.where(advance, phase + 1, phase),
               "t": jnp.where(advance, 0, t + 1).astype(jnp.int32)}
        return action, new

    return Oracle(init, act)
