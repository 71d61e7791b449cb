"""ANYmal C as an MJX-friendly MJCF, built once from example-robot-data's URDF and cached.

Built with ``mujoco.MjSpec`` from ``anymal_c_simple_description/urdf/anymal.urdf``; nothing from
the package is copied into the repo, and the compiled MJCF is cached under ``MODEL_KEY`` (a hash
of this module's source, see ``cache.source_key``) so a machine without example-robot-data can
load it.

Choices (constants from ManiSkill's ``anymal_c.py`` and ``quadruped_reach.py``):

- Floating base (free joint ``root``); fixed URDF links fuse into their parents (13 bodies).
- Inertia from the URDF only (``inertiafromgeom=false``; total 52.1 kg as in ManiSkill). The
  URDF's ``hatch`` link has a non-positive-definite inertia, which is replaced by its diagonal.
- Joint limits are ManiSkill's ANYmal URDF ranges (the example-robot-data URDF has wider
  ones). Joint *order* everywhere outside MuJoCo is ManiSkill's grouped order ``JOINTS``
  (all HAA, then all HFE, then all KFE); actuators follow it, so ``ctrl[i]`` drives
  ``JOINTS[i]``.
- Position actuators kp 80, kv 2, force ±100 N·m; targets are not clipped (as ManiSkill).
- Gravity, ManiSkill's rule: only the ``base`` link's own 6.222 kg feels gravity.
  In MuJoCo the base body is fused with its fixed children (26.37 kg), so it gets
  ``gravcomp = 1 - 6.222 / m_base`` and every leg body ``gravcomp = 1``. This is not a
  deviation; with full gravity the ±0.225 rad delta actions (at most 18 N·m of PD torque)
  cannot hold the knees.
- Contacts: only the four foot spheres collide (with the floor, contype 1 / conaffinity 0;
  the floor has contype 0 / conaffinity 1). Feet friction 1.15 = PhysX's average of the feet's
  2.0 and the ground's 0.3 (MuJoCo takes the max of the pair, and the floor keeps 0.3).
  Base and knee contacts are not simulated; the task detects them geometrically
  (``BASE_GEOMS`` / ``KNEE_GEOMS`` lowest points at the floor).
- Visuals: the URDF's collision primitives, cylinders turned into capsules (``mjx.ray``
  has no cylinders, and capsules are the cheaper ray test), coloured like ANYmal C (red shell
  and thighs, grey drives, black shanks and feet).
"""

from __future__ import annotations

import re
import sys

import mujoco
import numpy as np

from rzjax.tasks import cache

__all__ = [
    "BASE_GEOMS",
    "BASE_GRAVITY_MASS",
    "FEET",
    "FOOT_FRICTION",
    "JOINTS",
    "JOINT_RANGES",
    "KNEE_GEOMS",
    "MODEL_KEY",
    "PD_DAMPING",
    "PD_FORCE_LIMIT",
    "PD_STIFFNESS",
    "STANDING_HEIGHT",
    "STANDING_QPOS",
    "anymal_spec",
    "anymal_xml",
]

LEGS = ("LF", "RF", "LH", "RH")
JOINTS = tuple(f"{leg}_{j}" for j in ("HAA", "HFE", "KFE") for leg in LEGS)
STANDING_QPOS = (0.03, -0.03, 0.03, -0.03, 0.4, 0.4, -0.4, -0.4, -0.8, -0.8, 0.8, 0.8)
STANDING_HEIGHT = 0.545
JOINT_RANGES = {
    "LF_HAA": (-0.51, 0.49), "LH_HAA": (-0.51, 0.49),
    "RF_HAA": (-0.49, 0.51), "RH_HAA": (-0.49, 0.51),
    "LF_HFE": (-0.1, 0.9), "RF_HFE": (-0.1, 0.9),
    "LH_HFE": (-0.9, 0.1), "RH_HFE": (-0.9, 0.1),
    "LF_KFE": (-1.3, -0.3), "RF_KFE": (-1.3, -0.3),
    "LH_KFE": (0.3, 1.3), "RH_KFE": (0.3, 1.3),
}  # fmt: skip
PD_STIFFNESS = 80.0
PD_DAMPING = 2.0
PD_FORCE_LIMIT = 100.0
BASE_GRAVITY_MASS = 6.222
FOOT_FRICTION = 1.15
FOOT_RADIUS = 0.03
FEET = tuple(f"{leg}_foot" for leg in LEGS)
KNEE_GEOMS = tuple(f"{leg}_knee" for leg in LEGS)
BASE_GEOMS = ("base_box", "base_cap0", "base_cap1", "base_cap2", "base_cap3")

_RED = (0.78, 0.11, 0.10, 1.0)
_GREY = (0.55, 0.55, 0.57, 1.0)
_DARK = (0.18, 0.18, 0.19, 1.0)
_BLACK = (0.06, 0.06, 0.06, 1.0)


def _urdf_path():
    return cache.example_robot_data_dir() / "anymal_c_simple_description" / "urdf" / "anymal.urdf"


def _fix_inertias(urdf: str) -> str:
    """Replace non-positive-definite URDF inertia tensors by their diagonal."""

    def fix(match: re.Match) -> str:
        vals = dict(re.findall(r'(i[xyz]{2})="([^"]+)"', match.group(0)))
        full = np.array(
            [
                [vals["ixx"], vals["ixy"], vals["ixz"]],
                [vals["ixy"], vals["iyy"], vals["iyz"]],
                [vals["ixz"], vals["iyz"], vals["izz"]],
            ],
            dtype=float,
        )
        if np.all(np.linalg.eigvalsh(full) > 0):
            return match.group(0)
        return (
            f'<inertia ixx="{vals["ixx"]}" ixy="0" ixz="0" iyy="{vals["iyy"]}" iyz="0" '
            f'izz="{vals["izz"]}"/>'
        )

    return re.sub(r"<inertia\b[^>]*/>", fix, urdf)


def _style_geom(link: str, index: int, geom) -> None:
    """Name, colour and collision flags of one URDF collision geom (by its URDF link)."""
    if geom.type == mujoco.mjtGeom.mjGEOM_CYLINDER:
        geom.type = mujoco.mjtGeom.mjGEOM_CAPSULE
    geom.contype, geom.conaffinity, geom.condim = 0, 0, 3
    geom.group = 1
    leg = link[:2]
    if link == "base":
        geom.name = "base_box" if index == 0 else f"base_cap{index - 1}"
        geom.rgba = _RED
    elif link in ("face_front", "face_rear"):
        geom.name = f"{link}_{index}"
        geom.rgba = _DARK
    elif link.endswith("_HFE"):
        geom.name = f"{leg}_hip_drive"
        geom.rgba = _GREY
    elif link.endswith("_thigh_fixed"):
        geom.name = f"{leg}_thigh_{index}"
        geom.rgba = _RED
    elif link.endswith("_KFE"):
        geom.name = f"{leg}_knee"
        geom.rgba = _GREY
    elif link.endswith("_shank_fixed"):
        geom.name = f"{leg}_shank_{index}"
        geom.rgba = _BLACK
    elif link.endswith("_FOOT") and geom.type == mujoco.mjtGeom.mjGEOM_SPHERE:
        geom.name = f"{leg}_foot"
        geom.rgba = _BLACK
        geom.contype, geom.conaffinity = 1, 0
        geom.friction = (FOOT_FRICTION, 0.005, 0.0001)
        geom.group = 0
    elif link.endswith("_FOOT"):
        geom.name = f"{leg}_adapter"
        geom.rgba = _DARK
    else:
        geom.name = f"{link}_{index}"
        geom.rgba = _BLACK


def anymal_spec() -> mujoco.MjSpec:
    """The ANYmal C robot spec built from example-robot-data's URDF (host; needs the package)."""
    urdf = _fix_inertias(_urdf_path().read_text())
    spec = mujoco.MjSpec.from_string(urdf)
    spec.modelname = "anymal_c"
    spec.compiler.balanceinertia = True
    spec.compiler.discardvisual = False  # else MuJoCo drops our non-colliding visual geoms
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    for body in spec.bodies:
        for i, geom in enumerate(body.geoms):
            _style_geom(body.name, i, geom)
    base = spec.body("base")
    base.add_freejoint(name="root")
    for name, (lo, hi) in JOINT_RANGES.items():
        joint = spec.joint(name)
        joint.range = (lo, hi)
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    for name in JOINTS:
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=PD_STIFFNESS, kv=PD_DAMPING)
        act.forcerange = (-PD_FORCE_LIMIT, PD_FORCE_LIMIT)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    _set_gravity_rule(spec)
    return spec


def _set_gravity_rule(spec: mujoco.MjSpec) -> None:
    """ManiSkill's gravity: only the base link's own mass is pulled down."""
    model = spec.compile()  # fused masses are known only after compiling
    for b in range(1, model.nbody):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
        mass = float(model.body_mass[b])
        spec.body(name).gravcomp = (
            1.0 - BASE_GRAVITY_MASS / mass if name == "base" else 1.0
        )


def _standing_keyframe_qpos(model: mujoco.MjModel) -> np.ndarray:
    qpos = np.zeros(model.nq)
    qpos[:7] = (0.0, 0.0, STANDING_HEIGHT, 1.0, 0.0, 0.0, 0.0)
    for name, value in zip(JOINTS, STANDING_QPOS, strict=True):
        qpos[model.jnt_qposadr[model.joint(name).id]] = value
    return qpos


def _build_xml() -> str:
    spec = anymal_spec()
    model = spec.compile()
    spec.add_key(name="standing", qpos=_standing_keyframe_qpos(model), ctrl=STANDING_QPOS)
    spec.compile()
    return spec.to_xml()


# Everything the cached MJCF depends on is in this module (its only import is ``cache``).
MODEL_KEY = cache.source_key("anymal_c", sys.modules[__name__])


def anymal_xml() -> str:
    """The robot's MJCF text (cached; built from example-robot-data on a cache miss)."""
    return cache.cached_xml(MODEL_KEY, _build_xml)
