"""The Cartesian step every scripted Panda oracle acts through: a rate-limited TCP pose target
turned into an 8-D pd_joint_delta_pos action by one damped-least-squares IK step (pure JAX)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rzjax.tasks.panda import robot
from rzjax.tasks.panda.pose import clip_norm, down_mat, mat_to_rotvec, rotvec_to_mat, wrap_angle

__all__ = ["TOP_DOWN", "cartesian_action", "tcp_yaw"]

# Settings of the cube oracles, whose TCP always points down at the table: xy and z limited
# separately so a height correction is never diluted by travel; the arm action scaled as a
# whole (not clipped per joint) so its joint-space direction is kept; a lighter IK damping
# and rotation weight than the free-orientation oracles (peg, drawer), as tuned for them.
TOP_DOWN = {"split_z": True, "damping": 0.02, "rot_weight": 0.5, "preserve_direction": True}


def tcp_yaw(task, data) -> jax.Array:
    """Yaw of the TCP frame's x axis about world z (meaningful while the TCP points down)."""
    x = data.site_xmat[task.idx.tcp_site].reshape(3, 3)[:, 0]
    return jnp.arctan2(x[1], x[0])


def _limited_step(err: jax.Array, max_dp, split_z: bool) -> jax.Array:
    """The TCP translation of one step: ``err`` cut to ``max_dp`` m (xy and z apart if asked)."""
    if not split_z:
        return clip_norm(err, max_dp)
    xy_norm = jnp.sqrt(jnp.sum(err[:2] ** 2) + 1e-12)
    return jnp.concatenate(
        [err[:2] * jnp.minimum(1.0, max_dp / xy_norm), jnp.clip(err[2:], -max_dp, max_dp)]
    )


def cartesian_action(
    task,
    data,
    target_pos: jax.Array,
    gripper: jax.Array | float,
    *,
    target_mat: jax.Array | None = None,
    yaw: jax.Array | float | None = None,
    max_dp: jax.Array | float = 0.05,
    max_dr: jax.Array | float = 0.25,
    split_z: bool = False,
    damping: float = 0.05,
    rot_weight: float = 1.0,
    gain: jax.Array | float = 1.0,
    preserve_direction: bool = False,
) -> jax.Array:
    """8-D action moving the TCP toward a pose by at most ``max_dp`` m and ``max_dr`` rad.

    The orientation is either ``target_mat`` (any 3x3 TCP frame; the rotation error is cut as
    an axis-angle vector, so the hand turns about one axis) or ``yaw`` (a downward TCP,
    ``down_mat(yaw)``; only the yaw is stepped, so the slow wrist does not throttle the
    translation). Limiting the Cartesian error before the IK step keeps the TCP near a
    straight line, which per-joint clipping alone would bend. ``gripper`` is the raw gripper
    action; ``damping``, ``rot_weight``, ``gain`` and ``preserve_direction`` go to
    ``robot.ik_action`` (``gain`` 2 compensates the drives' lag: with kp 1000 and kv 100 a
    joint covers only about half of a commanded delta within one 0.05 s step).
    """
    if (target_mat is None) == (yaw is None):
        raise ValueError("cartesian_action takes exactly one of target_mat and yaw")
    pos = data.site_xpos[task.idx.tcp_site]
    step_pos = pos + _limited_step(target_pos - pos, max_dp, split_z)
    if yaw is None:
        cur = data.site_xmat[task.idx.tcp_site].reshape(3, 3)
        w = clip_norm(mat_to_rotvec(target_mat @ cur.T), max_dr)
        step_mat = rotvec_to_mat(w) @ cur
    else:
        cur_yaw = tcp_yaw(task, data)
        step_mat = down_mat(cur_yaw + jnp.clip(wrap_angle(yaw - cur_yaw), -max_dr, max_dr))
    return robot.ik_action(
        task.mjx_model,
        data,
        task.idx,
        step_pos,
        step_mat,
        jnp.asarray(gripper, jnp.float32),
        damping=damping,
        rot_weight=rot_weight,
        gain=gain,
        preserve_direction=preserve_direction,
    )
