"""Contact forces from MJX data and ManiSkill's Panda ``is_grasping`` test (pure JAX)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from mujoco import mjx

from rzjax.tasks.panda import robot

__all__ = ["contact_force_on", "is_grasping"]


def contact_force_on(m: mjx.Model, data: mjx.Data, geom: int, other: int) -> jax.Array:
    """World-frame contact force (N, 3) that ``other`` exerts on ``geom``, summed over contacts.

    Works for condim-3 contacts with elliptic cones (rows = normal, tangent1, tangent2 forces)
    and pyramidal cones (rows = the 4 pyramid edges n +- mu t_i). MuJoCo's contact normal
    points from geom1 to geom2, so the force on geom2 is +frame^T f.
    """
    con = data._impl.contact
    efc = data._impl.efc_force
    as_g2 = (con.geom1 == other) & (con.geom2 == geom)
    as_g1 = (con.geom1 == geom) & (con.geom2 == other)
    sign = as_g2.astype(jnp.float32) - as_g1.astype(jnp.float32)
    rows = con.efc_address[:, None] + jnp.arange(4)[None, :]
    f = efc[jnp.clip(rows, 0, efc.shape[0] - 1)]
    normal, t1, t2 = con.frame[:, 0], con.frame[:, 1], con.frame[:, 2]
    if m.opt.cone == mjx.ConeType.ELLIPTIC:
        world = f[:, :1] * normal + f[:, 1:2] * t1 + f[:, 2:3] * t2
    else:
        mu1, mu2 = con.friction[:, :1], con.friction[:, 1:2]
        world = (
            (f[:, 0:1] + f[:, 1:2]) * normal
            + (f[:, 0:1] - f[:, 1:2]) * mu1 * t1
            + (f[:, 2:3] + f[:, 3:4]) * normal
            + (f[:, 2:3] - f[:, 3:4]) * mu2 * t2
        )
    active = (con.efc_address >= 0) & (con.dist <= con.includemargin)
    return jnp.sum((sign * active)[:, None] * world, axis=0)


def is_grasping(
    m: mjx.Model,
    data: mjx.Data,
    idx: robot.PandaIndices,
    obj: int,
    pads: tuple[int, int] | None = None,
    min_force: float = 0.5,
    max_angle_deg: float = 85.0,
) -> jax.Array:
    """ManiSkill's ``is_grasping``: each pad pushed by ``obj`` with >= ``min_force`` N, the
    force within ``max_angle`` of that finger's opening direction (left +y, right -y).

    ``pads`` are the (left, right) geoms that make the fingers' contacts (default the box pads
    ``idx.left_pad``, ``idx.right_pad``; ``mjcf.CAPSULE_PADS`` in stiff-grip models).
    """
    opening = data.xmat[idx.hand_body][:, 1]  # hand +y = left finger's opening direction
    cos_max = math.cos(math.radians(max_angle_deg))
    left, right = pads if pads is not None else (idx.left_pad, idx.right_pad)
    ok = jnp.asarray(True)
    for pad, direction in ((left, opening), (right, -opening)):
        f = contact_force_on(m, data, pad, obj)
        norm = jnp.linalg.norm(f)
        cos = f @ direction / jnp.maximum(norm, 1e-9)
        ok = ok & (norm >= min_force) & (cos >= cos_max)
    return ok
