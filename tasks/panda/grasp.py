"""Contact forces from MJX data and ManiSkill's Panda ``is_grasping`` test (pure JAX).

With MJX's JAX backend the forces are summed from the per-env contact list
(``contact_force_on``). MuJoCo Warp (``impl="warp"``) keeps one contact list for all envs of a
vmapped call, which a per-env function cannot read, so there each (object, pad) pair gets a
MuJoCo contact sensor (``add_pad_sensors``: net force on the pad in the world frame) and
``is_grasping`` reads ``sensordata``. MJX's JAX backend has no such sensor ("netforce" is not
implemented), and its models get none.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx

from rzjax.tasks.panda import robot

__all__ = ["add_pad_sensors", "contact_force_on", "is_grasping", "pad_sensors"]

_SENSOR_PREFIX = "pad_force:"
_FORCE, _NETFORCE = 2, 3  # mjtConDataField bit 1 (force) and mjtConReduce netforce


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


def add_pad_sensors(
    spec: mujoco.MjSpec, pairs: list[tuple[str, str, float]], pads: tuple[str, ...]
) -> None:
    """Give every pair of ``pairs`` with a pad of ``pads`` a contact sensor: the net force
    (world frame, N) the other geom exerts on the pad, as ``contact_force_on(pad, other)``."""
    for g1, g2, _ in pairs:
        for pad, other in ((g1, g2), (g2, g1)):
            if pad in pads and other not in pads:
                # MuJoCo's contact sensor reports the force of its geom1 on its geom2.
                spec.add_sensor(
                    name=f"{_SENSOR_PREFIX}{other}>{pad}",
                    type=mujoco.mjtSensor.mjSENS_CONTACT,
                    objtype=mujoco.mjtObj.mjOBJ_GEOM,
                    objname=other,
                    reftype=mujoco.mjtObj.mjOBJ_GEOM,
                    refname=pad,
                    intprm=[_FORCE, _NETFORCE, 1],
                )


def pad_sensors(m: mujoco.MjModel) -> dict[tuple[int, int], int]:
    """``(pad geom, other geom) -> sensordata address`` of the ``add_pad_sensors`` sensors."""
    out = {}
    for i in range(m.nsensor):
        name = m.sensor(i).name
        if name.startswith(_SENSOR_PREFIX):
            other, pad = name[len(_SENSOR_PREFIX):].split(">")
            out[(m.geom(pad).id, m.geom(other).id)] = int(m.sensor_adr[i])
    return out


def _sensed_force_on(
    data: mjx.Data, sensors: Mapping[tuple[int, int], int], geom: int, other: int
) -> jax.Array:
    """``contact_force_on`` read from the pad sensors (zero for a pair that cannot collide)."""
    adr = sensors.get((geom, other))
    return jnp.zeros(3) if adr is None else data.sensordata[adr : adr + 3]


def is_grasping(
    m: mjx.Model,
    data: mjx.Data,
    idx: robot.PandaIndices,
    obj: int,
    pads: tuple[int, int] | None = None,
    min_force: float = 0.5,
    max_angle_deg: float = 85.0,
    sensors: Mapping[tuple[int, int], int] | None = None,
) -> jax.Array:
    """ManiSkill's ``is_grasping``: each pad pushed by ``obj`` with >= ``min_force`` N, the
    force within ``max_angle`` of that finger's opening direction (left +y, right -y).

    ``pads`` are the (left, right) geoms that make the fingers' contacts (default the box pads
    ``idx.left_pad``, ``idx.right_pad``; ``mjcf.CAPSULE_PADS`` in stiff-grip models).
    ``sensors`` (``pad_sensors`` of a model built with ``add_pad_sensors``) reads the forces
    from ``sensordata`` instead of the contact list: needed with MuJoCo Warp.
    """
    opening = data.xmat[idx.hand_body][:, 1]  # hand +y = left finger's opening direction
    cos_max = math.cos(math.radians(max_angle_deg))
    left, right = pads if pads is not None else (idx.left_pad, idx.right_pad)
    ok = jnp.asarray(True)
    for pad, direction in ((left, opening), (right, -opening)):
        if sensors is None:
            f = contact_force_on(m, data, pad, obj)
        else:
            f = _sensed_force_on(data, sensors, pad, obj)
        norm = jnp.linalg.norm(f)
        cos = f @ direction / jnp.maximum(norm, 1e-9)
        ok = ok & (norm >= min_force) & (cos >= cos_max)
    return ok
