"""Building blocks of the scripted Panda oracles: top-down TCP poses and rate-limited IK steps."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rzjax.tasks import panda

__all__ = ["down_mat", "move_action", "tcp_yaw", "wrap_angle", "wrap_yaw_quarter"]


def down_mat(yaw: jax.Array | float = 0.0) -> jax.Array:
    """TCP frame pointing down (z = -world z), its x axis at ``yaw`` about world z.

    ``yaw = 0`` is the rest pose's TCP frame diag(1, -1, -1); the fingers open along its y.
    """
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    rz = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return rz @ jnp.diag(jnp.array([1.0, -1.0, -1.0]))


def wrap_yaw_quarter(yaw: jax.Array) -> jax.Array:
    """A cube's yaw folded into [-pi/4, pi/4] (its four faces are equivalent for a grasp)."""
    q = jnp.pi / 2
    return yaw - q * jnp.round(yaw / q)


def tcp_yaw(task, data) -> jax.Array:
    """Yaw of the TCP frame's x axis about world z (meaningful while the TCP points down)."""
    x = data.site_xmat[task.idx.tcp_site].reshape(3, 3)[:, 0]
    return jnp.arctan2(x[1], x[0])


def move_action(
    task,
    data,
    target_pos: jax.Array,
    yaw: jax.Array | float,
    gripper: jax.Array | float,
    *,
    max_dp: jax.Array | float = 0.04,
    max_dyaw: float = 0.06,
    gain: jax.Array | float = 2.0,
) -> jax.Array:
    """8-D action stepping a downward TCP at most ``max_dp`` m (in xy, and in z) and
    ``max_dyaw`` rad toward position ``target_pos`` and yaw ``yaw`` (see ``down_mat``).

    Limiting the Cartesian error before the damped-least-squares step keeps the TCP near a
    straight line, and limiting the yaw step keeps the slow wrist from throttling the
    translation; the arm action is scaled as a whole (not clipped per joint) so its
    joint-space direction is kept. ``gain`` 2 compensates the drives' lag: with kp 1000 and
    kv 100 a joint covers only about half of a commanded delta within one 0.05 s step.
    """
    pos = data.site_xpos[task.idx.tcp_site]
    err = target_pos - pos
    # xy and z are limited separately so a height correction is never diluted by travel.
    xy_norm = jnp.sqrt(jnp.sum(err[:2] ** 2) + 1e-12)
    step = jnp.concatenate(
        [err[:2] * jnp.minimum(1.0, max_dp / xy_norm), jnp.clip(err[2:], -max_dp, max_dp)]
    )
    cur = tcp_yaw(task, data)
    dyaw = jnp.clip(wrap_angle(yaw - cur), -max_dyaw, max_dyaw)
    return panda.ik_action(
        task.mjx_model,
        data,
        task.idx,
        pos + step,
        down_mat(cur + dyaw),
        jnp.asarray(gripper, jnp.float32),
        damping=0.02,
        rot_weight=0.5,
        gain=gain,
        preserve_direction=True,
    )


def wrap_angle(x: jax.Array) -> jax.Array:
    """Angle wrapped to [-pi, pi)."""
    return (x + jnp.pi) % (2 * jnp.pi) - jnp.pi
