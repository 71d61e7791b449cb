"""ManiSkill's table-top scene (table, ground, lights) in an MjSpec, plus camera conversion.

Collision bits shared by every table task (MuJoCo collides two geoms when
``contype_a & conaffinity_b`` or ``contype_b & conaffinity_a`` is non-zero):

* ``STATIC`` (table top; the ground when there is no table): contype 1, conaffinity 4.
* ``OBJECT`` (cubes, pegs, drawers): contype 2, conaffinity 1 | 2 | 4 | 8 (everything).
* ``ROBOT`` (finger pads): contype 4, conaffinity 0 -> pads touch objects and the table.
* ``HAND`` (hand capsule): contype 8, conaffinity 0 -> the hand touches objects only.

So robot-robot and static-static pairs never reach the collision pipeline; the arm links
themselves carry no collision geoms at all. In table scenes the ground 0.92 m below is visual
only (nothing can reach it without falling off the table). Visible geoms are in groups 0-2,
collision-only geoms in group 3 (hidden by renderers by default).

The table's collision is the plane z = 0 rather than ManiSkill's box: inside the table's
footprint (x in [-0.7245, 0.4845], y in [-1.209, 1.209]) both give the same contacts, and a
plane-box contact is far cheaper in MJX than a box-box one. The table box itself is visual.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

STATIC_BITS = {"contype": 1, "conaffinity": 4}
OBJECT_BITS = {"contype": 2, "conaffinity": 15}
ROBOT_BITS = {"contype": 4, "conaffinity": 0}
HAND_BITS = {"contype": 8, "conaffinity": 0}
VISUAL_BITS = {"contype": 0, "conaffinity": 0}

TABLE_HALF_SIZE = (0.6045, 1.209, 0.45982145)  # world-frame half-sizes (yaw +pi/2 applied).
TABLE_CENTER = (-0.12, 0.0, -0.45982145)
GROUND_Z = -0.919643
DEFAULT_FRICTION = 0.3  # ManiSkill's default physical material.
TABLE_RGBA = (0.76, 0.62, 0.45, 1.0)  # light wood, close to ManiSkill's table.glb.

__all__ = [
    "GROUND_Z",
    "HAND_BITS",
    "OBJECT_BITS",
    "ROBOT_BITS",
    "STATIC_BITS",
    "VISUAL_BITS",
    "add_camera",
    "add_pairs",
    "add_table_scene",
    "look_at_xyaxes",
    "new_spec",
    "pair_friction",
    "set_solver",
]


CONES = ("pyramidal", "elliptic")  # MuJoCo friction cones the tasks accept

def new_spec(**solver) -> mujoco.MjSpec:
    """An empty spec with the MJX-friendly solver options of the Panda tasks."""
    spec = mujoco.MjSpec()
    set_solver(spec, **solver)
    return spec


def set_solver(
    spec: mujoco.MjSpec,
    *,
    sim_dt: float = 0.01,
    iterations: int = 4,
    ls_iterations: int = 8,
    cone: str = "pyramidal",
) -> None:
    """Implicitfast, few Newton iterations, no Euler damping: MJX's fast, stable settings."""
    if cone not in CONES:
        raise ValueError(f"cone must be one of {CONES}, got {cone!r}")
    spec.option.timestep = sim_dt
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.iterations = iterations
    spec.option.ls_iterations = ls_iterations
    spec.option.cone = (
        mujoco.mjtCone.mjCONE_PYRAMIDAL if cone == "pyramidal" else mujoco.mjtCone.mjCONE_ELLIPTIC
    )
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    spec.option.gravity = (0.0, 0.0, -9.81)
    spec.compiler.degree = False


def pair_friction(mu_a: float, mu_b: float) -> float:
    """PhysX's default friction combine rule (average), used for explicit MuJoCo pairs."""
    return 0.5 * (mu_a + mu_b)


def add_pairs(
    spec: mujoco.MjSpec,
    pairs: list[tuple[str, str, float]],
    *,
    solref: tuple[float, ...] | None = None,
    solimp: tuple[float, ...] | None = None,
) -> None:
    """Make ``pairs`` (geom1, geom2, friction) the only collisions of ``spec`` (condim 3).

    ``solref``/``solimp`` (MuJoCo's defaults when None) apply to every pair.
    """
    for g in spec.geoms:
        g.contype, g.conaffinity = 0, 0
    stiffness = {k: v for k, v in (("solref", solref), ("solimp", solimp)) if v is not None}
    for g1, g2, mu in pairs:
        spec.add_pair(
            name=f"{g1}-{g2}",
            geomname1=g1,
            geomname2=g2,
            condim=3,
            friction=(mu, mu, 0.005, 0.0001, 0.0001),
            **stiffness,
        )


def add_table_scene(spec: mujoco.MjSpec, *, table: bool = True) -> None:
    """Add ManiSkill's lights, checker ground at z=-0.9196 and (optionally) the table."""
    spec.visual.headlight.ambient = (0.3, 0.3, 0.3)  # ManiSkill's ambient light.
    spec.visual.headlight.diffuse = (0.0, 0.0, 0.0)
    spec.visual.headlight.specular = (0.0, 0.0, 0.0)
    for i, direction in enumerate(((1.0, 1.0, -1.0), (0.0, 0.0, -1.0))):
        d = np.asarray(direction) / np.linalg.norm(direction)
        light = spec.worldbody.add_light(name=f"sun{i}")
        light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        light.dir = d
        light.pos = -2.0 * d
        light.diffuse = (1.0, 1.0, 1.0)
        light.specular = (0.1, 0.1, 0.1)
        light.castshadow = i == 1

    spec.add_texture(
        name="grid",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=(0.85, 0.85, 0.85),
        rgb2=(0.65, 0.65, 0.65),
        width=512,
        height=512,
    )
    mat = spec.add_material(name="grid")
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    mat.texrepeat = (100.0, 100.0)
    ground = spec.worldbody.add_geom(
        name="ground",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=(50.0, 50.0, 0.1),
        pos=(0.0, 0.0, GROUND_Z if table else 0.0),
        material="grid",
        friction=(DEFAULT_FRICTION, 0.005, 0.0001),
        **(VISUAL_BITS if table else STATIC_BITS),
    )
    ground.group = 0
    if not table:
        return
    spec.worldbody.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=TABLE_HALF_SIZE,
        pos=TABLE_CENTER,
        rgba=TABLE_RGBA,
        group=1,
        **VISUAL_BITS,
    )
    # The collision stand-in for the table box (see the module docstring).
    spec.worldbody.add_geom(
        name="table_top",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=(TABLE_HALF_SIZE[0], TABLE_HALF_SIZE[1], 0.1),
        pos=(TABLE_CENTER[0], 0.0, 0.0),
        rgba=(0.0, 0.0, 0.0, 0.0),
        group=3,
        friction=(DEFAULT_FRICTION, 0.005, 0.0001),
        **STATIC_BITS,
    )


def look_at_xyaxes(eye, target, up=(0.0, 0.0, 1.0)) -> tuple[float, ...]:
    """MuJoCo camera ``xyaxes`` (right, up) for SAPIEN's ``look_at(eye, target, up)``.

    SAPIEN's frame is x = forward, y = left = up x forward, z = up (re-orthogonalised);
    MuJoCo cameras look along -z with +y up, so x_cam = -left and y_cam = true up.
    """
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    forward = target - eye
    forward /= np.linalg.norm(forward)
    left = np.cross(up, forward)
    if np.linalg.norm(left) < 1e-9:
        raise ValueError(f"look_at: up {tuple(up)} is parallel to the view direction")
    left /= np.linalg.norm(left)
    true_up = np.cross(forward, left)
    return tuple(float(x) for x in np.concatenate([-left, true_up]))


def add_camera(
    spec: mujoco.MjSpec, name: str, eye, target, fovy_rad: float, up=(0.0, 0.0, 1.0)
) -> None:
    """Add a fixed world camera equal to ManiSkill's ``look_at`` pose with vertical FOV."""
    cam = spec.worldbody.add_camera(name=name, pos=tuple(float(x) for x in eye))
    xy = np.asarray(look_at_xyaxes(eye, target, up)).reshape(2, 3)
    z = np.cross(xy[0], xy[1])
    mat = np.stack([xy[0], xy[1], z], axis=1)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, mat.reshape(-1))
    cam.quat = quat
    cam.fovy = math.degrees(fovy_rad)
