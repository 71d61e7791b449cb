"""Rotation and pose maths shared by the Panda tasks and their scripted oracles (pure JAX)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax import math as bm

__all__ = [
    "clip_norm",
    "down_mat",
    "mat_to_quat",
    "mat_to_rotvec",
    "rotvec_to_mat",
    "wrap_angle",
    "wrap_yaw_quarter",
    "yaw_quat",
]


def mat_to_quat(mat: jax.Array) -> jax.Array:
    """Rotation matrix to a wxyz unit quaternion (branch-free, jit-friendly)."""
    m00, m01, m02 = mat[0, 0], mat[0, 1], mat[0, 2]
    m10, m11, m12 = mat[1, 0], mat[1, 1], mat[1, 2]
    m20, m21, m22 = mat[2, 0], mat[2, 1], mat[2, 2]
    w = jnp.sqrt(jnp.maximum(0.0, 1.0 + m00 + m11 + m22)) / 2
    x = jnp.sqrt(jnp.maximum(0.0, 1.0 + m00 - m11 - m22)) / 2
    y = jnp.sqrt(jnp.maximum(0.0, 1.0 - m00 + m11 - m22)) / 2
    z = jnp.sqrt(jnp.maximum(0.0, 1.0 - m00 - m11 + m22)) / 2
    x = jnp.copysign(x, m21 - m12)
    y = jnp.copysign(y, m02 - m20)
    z = jnp.copysign(z, m10 - m01)
    q = jnp.stack([w, x, y, z])
    return q / jnp.linalg.norm(q)


def yaw_quat(yaw: jax.Array) -> jax.Array:
    """wxyz quaternion of a rotation by ``yaw`` about world +z."""
    half = 0.5 * yaw
    return jnp.stack([jnp.cos(half), 0.0 * half, 0.0 * half, jnp.sin(half)])


def clip_norm(v: jax.Array, max_norm: jax.Array | float) -> jax.Array:
    """``v`` scaled down so its Euclidean norm is at most ``max_norm``."""
    n = jnp.sqrt(jnp.sum(v * v) + 1e-12)
    return v * jnp.minimum(1.0, max_norm / n)


def mat_to_rotvec(mat: jax.Array) -> jax.Array:
    """Axis-angle vector (angle in [0, pi]) of a rotation matrix, via its quaternion."""
    q = mat_to_quat(mat)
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


def down_mat(yaw: jax.Array | float = 0.0) -> jax.Array:
    """TCP frame pointing down (z = -world z), its x axis at ``yaw`` about world z.

    ``yaw = 0`` is the rest pose's TCP frame diag(1, -1, -1); the fingers open along its y.
    """
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    rz = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return rz @ jnp.diag(jnp.array([1.0, -1.0, -1.0]))


def wrap_angle(x: jax.Array) -> jax.Array:
    """Angle wrapped to [-pi, pi)."""
    return (x + jnp.pi) % (2 * jnp.pi) - jnp.pi


def wrap_yaw_quarter(yaw: jax.Array) -> jax.Array:
    """A cube's yaw folded into [-pi/4, pi/4] (its four faces are equivalent for a grasp)."""
    q = jnp.pi / 2
    return yaw - q * jnp.round(yaw / q)
