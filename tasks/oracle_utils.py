"""Pose maths and a rate-limited Cartesian step shared by the scripted Panda oracles (pure JAX)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax import math as bm

from rzjax.tasks import panda

__all__ = [
    "clip_norm",
    "mat_to_rotvec",
    "pose_step_action",
    "rotvec_to_mat",
    "yaw_quat",
]


def yaw_quat(yaw: jax.Array) -> jax.Array:
    """wxyz quaternion of a rotation by ``yaw`` about world +z."""
    half = 0.5 * yaw
    return jnp.stack([jnp.cos(half), 0.0 * half, 0.0 * half, jnp.sin(half)])


def clip_norm(v: jax.Array, max_norm: float) -> jax.Array:
    """``v`` scaled down so its Euclidean norm is at most ``max_norm``."""
    n = jnp.sqrt(jnp.sum(v * v) + 1e-12)
    return v * jnp.minimum(1.0, max_norm / n)


def mat_to_rotvec(mat: jax.Array) -> jax.Array:
    """Axis-angle vector (angle in [0, pi]) of a rotation matrix, via its quaternion."""
    q = panda.mat_to_quat(mat)
    q = jnp.where(q[0] < 0, -q, q)
    v = q[1:]
    s = jnp.sqrt(jnp.sum(v * v) + 1e-16)
    return 2.0 * jnp.arctan2(s, q[0]) * v / s


def rotvec_to_mat(w: jax.Array) -> jax.Array:
    """Rotation matrix of an axis-angle vector."""
    angle = jnp.sqrt(jnp.sum(w * w) + 1e-16)
    axis = w / angle
    q = jnp.concatenate([jnp.cos(0.5 * angle)[None], jnp.sin(0.5 * angle) * axis])
    return bm.quat_to_3x3(q)


def pose_step_action(
    mjx_model,
    data,
    idx: panda.PandaIndices,
    target_pos: jax.Array,
    target_mat: jax.Array,
    gripper: jax.Array,
    *,
    max_dp: float = 0.05,
    max_dr: float = 0.25,
) -> jax.Array:
    """An 8-D action moving the TCP toward a pose, at most ``max_dp`` m / ``max_dr`` rad a step.

    Clamping the Cartesian error before the damped-least-squares step keeps the path close to
    a straight line and a single-axis rotation (per-joint clipping alone would bend it).
    """
    pos = data.site_xpos[idx.tcp_site]
    cur = data.site_xmat[idx.tcp_site].reshape(3, 3)
    step_pos = pos + clip_norm(target_pos - pos, max_dp)
    w = clip_norm(mat_to_rotvec(target_mat @ cur.T), max_dr)
    step_mat = rotvec_to_mat(w) @ cur
    return panda.ik_action(mjx_model, data, idx, step_pos, step_mat, gripper, rot_weight=1.0)
