"""The Franka Panda of ManiSkill: constants, model indices and pure-JAX controller helpers.

The model itself (example-robot-data URDF -> MjSpec -> cached MJCF; its kinematics, primitive
visuals, collision pads, armature and actuators) is built by ``rzjax.tasks.panda.mjcf``.

Controller ``pd_joint_delta_pos``: action 8-D in [-1, 1]; arm target = measured qpos + 0.1 a,
gripper target 0.015 + 0.025 a in [-0.01, 0.04] m for both fingers.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco

from rzjax.tasks.panda.pose import mat_to_quat

BASE_POS = (-0.615, 0.0, 0.0)
ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
JOINTS = ARM_JOINTS + FINGER_JOINTS
REST_QPOS = (0.0, math.pi / 8, 0.0, -5 * math.pi / 8, 0.0, 3 * math.pi / 4, math.pi / 4, 0.04, 0.04)
TCP_OFFSET = 0.1034
ARM_DELTA = 0.1  # rad per control step at |a| = 1.
GRIPPER_LOW, GRIPPER_HIGH = -0.01, 0.04
FINGER_FRICTION = 2.0
ACTION_SIZE = 8

__all__ = [
    "ACTION_SIZE",
    "BASE_POS",
    "REST_QPOS",
    "PandaIndices",
    "gripper_ctrl",
    "ik_action",
    "joint_delta_ctrl",
    "rest_qpos",
    "sanitize_action",
    "tcp_pose",
]


# -- indices and pure-JAX helpers ---------------------------------------------------------
class PandaIndices(NamedTuple):
    """Addresses of the Panda inside a compiled task model (Python ints / tuples)."""

    qpos: tuple[int, ...]  # 9 qpos addresses, ManiSkill's joint order
    dof: tuple[int, ...]  # 9 dof addresses
    act: tuple[int, ...]  # 9 actuator ids (7 arm + 2 fingers)
    tcp_site: int
    hand_body: int
    left_pad: int
    right_pad: int
    hand_geom: int

    @classmethod
    def from_model(cls, m: mujoco.MjModel) -> PandaIndices:
        """Look the Panda's joints, actuators, site and pads up by name."""
        jid = [m.joint(n).id for n in JOINTS]
        return cls(
            qpos=tuple(int(m.jnt_qposadr[j]) for j in jid),
            dof=tuple(int(m.jnt_dofadr[j]) for j in jid),
            act=tuple(m.actuator(n.replace("panda_", "act_")).id for n in JOINTS),
            tcp_site=m.site("tcp").id,
            hand_body=m.body("panda_hand").id,
            left_pad=m.geom("left_pad").id,
            right_pad=m.geom("right_pad").id,
            hand_geom=m.geom("hand_capsule").id,
        )


def sanitize_action(action: jax.Array, size: int = ACTION_SIZE) -> tuple[jax.Array, jax.Array]:
    """Check the shape (host-time error), zero non-finite entries, clip to [-1, 1].

    Returns ``(action, was_bad)`` where ``was_bad`` flags a non-finite input.
    """
    action = jnp.asarray(action)
    if action.shape != (size,):
        raise ValueError(f"action must have shape ({size},), got {tuple(action.shape)}")
    bad = ~jnp.all(jnp.isfinite(action))
    clean = jnp.clip(jnp.where(jnp.isfinite(action), action, 0.0), -1.0, 1.0)
    return clean.astype(jnp.float32), bad


def gripper_ctrl(a: jax.Array) -> jax.Array:
    """Absolute finger target in [-0.01, 0.04] m for a gripper action in [-1, 1]."""
    mid, half = 0.5 * (GRIPPER_HIGH + GRIPPER_LOW), 0.5 * (GRIPPER_HIGH - GRIPPER_LOW)
    return mid + half * a


def joint_delta_ctrl(robot_qpos: jax.Array, action: jax.Array) -> jax.Array:
    """pd_joint_delta_pos: 9 actuator targets from the 9 measured joints and an 8-D action."""
    g = gripper_ctrl(action[7])
    return jnp.concatenate([robot_qpos[:7] + ARM_DELTA * action[:7], jnp.stack([g, g])])


def rest_qpos(rng: jax.Array, noise: float = 0.02, j7: float = math.pi / 4) -> jax.Array:
    """ManiSkill's rest keyframe plus N(0, noise) on the arm joints; fingers open at 0.04."""
    base = jnp.asarray(REST_QPOS, jnp.float32).at[6].set(j7)
    arm_noise = noise * jax.random.normal(rng, (7,))
    return base.at[:7].add(arm_noise)


def tcp_pose(data, idx: PandaIndices) -> jax.Array:
    """TCP pose [x, y, z, qw, qx, qy, qz] from the data's site frame."""
    pos = data.site_xpos[idx.tcp_site]
    mat = data.site_xmat[idx.tcp_site].reshape(3, 3)
    return jnp.concatenate([pos, mat_to_quat(mat)])


def ik_action(
    mjx_model,
    data,
    idx: PandaIndices,
    target_pos: jax.Array,
    target_mat: jax.Array | None,
    gripper: jax.Array,
    *,
    damping: float = 0.05,
    rot_weight: float = 0.5,
    gain: float = 1.0,
    preserve_direction: bool = False,
) -> jax.Array:
    """One damped-least-squares step toward a TCP pose, as an 8-D pd_joint_delta_pos action.

    ``target_mat`` (3x3, columns = world axes of the desired TCP frame) may be None for a
    position-only target. ``gripper`` is the raw gripper action in [-1, 1]. Uses ``mjx.jac`` at
    the TCP point on the hand body; the data must hold current kinematics. ``gain`` scales the
    joint step; ``preserve_direction`` scales the 7 arm actions together (instead of clipping
    each) so the commanded joint-space direction is kept.
    """
    from mujoco import mjx

    pos = data.site_xpos[idx.tcp_site]
    jacp, jacr = mjx.jac(mjx_model, data, pos, jnp.asarray(idx.hand_body))
    arm = jnp.asarray(idx.dof[:7])
    jp, jr = jacp[arm].T, jacr[arm].T  # (3, 7)
    err_p = target_pos - pos
    if target_mat is None:
        jac, err = jp, err_p
    else:
        cur = data.site_xmat[idx.tcp_site].reshape(3, 3)
        err_r = 0.5 * jnp.sum(jnp.cross(cur.T, target_mat.T), axis=0)
        jac = jnp.concatenate([jp, rot_weight * jr])
        err = jnp.concatenate([err_p, rot_weight * err_r])
    jjt = jac @ jac.T + damping**2 * jnp.eye(jac.shape[0])
    dq = jac.T @ jnp.linalg.solve(jjt, err)
    a_arm = gain * dq / ARM_DELTA
    if preserve_direction:
        a_arm = a_arm / jnp.maximum(1.0, jnp.max(jnp.abs(a_arm)))
    a_arm = jnp.clip(a_arm, -1.0, 1.0)
    return jnp.concatenate([a_arm, jnp.reshape(gripper, (1,))]).astype(jnp.float32)
