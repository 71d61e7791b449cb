"""Building the Panda (host side): example-robot-data's URDF -> MjSpec -> cached MJCF.

Model (cached under ``PANDA_KEY``, a hash of this module's source and build inputs):

* Kinematics and inertias are read from ``panda_description/urdf/panda.urdf`` (the same arm
  as ManiSkill's ``panda_v2.urdf``); the fixed ``link8``/``hand`` joints are folded into one
  ``panda_hand`` body, a ``tcp`` site sits 0.1034 m along its +z.
* Visuals are primitives fitted at build time to the package's STL collision meshes (one
  white capsule per link along the vertices' principal axis, dark-grey rings at the joints, a
  dark-grey box hand, the URDF's four finger boxes), because MuJoCo cannot read the DAE
  visuals and the in-graph renderer only ray-casts primitives.
* Collisions (``ROBOT`` bits of ``tasks.scene``): only a box pad at each finger tip (the URDF's
  "rubber tip" box, friction 2.0 as ManiSkill's finger material) and a hand capsule. The arm
  links never collide (ManiSkill's arm meshes rarely touch anything in these tasks).
* Arm and finger joints get armature 0.1 (MuJoCo stability at 0.01 s steps and working
  finger contacts; see ``ARM_ARMATURE``, ``FINGER_ARMATURE``).
* ``gravcomp=1`` on every robot body: ManiSkill disables gravity on the robot links.
* Position actuators kp 1000, kv 100, force +-100 on the 7 arm joints and on each finger (the
  two finger actuators receive the same target, as ManiSkill's mimic controller).

``new_panda_spec(stiff_grip=True)`` is the variant of the tasks that squeeze an object hard
(peg_insertion, open_drawer): a capsule contact pad inside each rubber tip, every Panda joint at
armature 0.5, and ``STIFF_CONTACT`` for the task's contact pairs (see ``add_capsule_pads``).

Runtime constants and the pure-JAX controller helpers live in ``rzjax.tasks.panda.robot``.
"""

from __future__ import annotations

import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from rzjax.tasks import cache
from rzjax.tasks.panda.robot import (
    BASE_POS,
    FINGER_FRICTION,
    FINGER_JOINTS,
    GRIPPER_HIGH,
    GRIPPER_LOW,
    JOINTS,
    TCP_OFFSET,
)
from rzjax.tasks.scene import HAND_BITS, ROBOT_BITS, VISUAL_BITS

__all__ = [
    "BOX_PADS",
    "CAPSULE_PADS",
    "PANDA_KEY",
    "STIFF_CONTACT",
    "add_capsule_pads",
    "contact_pads",
    "new_panda_spec",
    "panda_mjcf",
    "stiffen_joints",
]

KP, KV, FORCE_LIMIT = 1000.0, 100.0, 100.0
# Rotor inertia on the arm joints (Menagerie's Panda value). PhysX's reduced-coordinate drives
# stay stable without it, but MuJoCo's force-limited kp=1000 drive on the light wrist joints
# oscillates at 0.01 s steps (the clamp removes the implicit damping) without it.
ARM_ARMATURE = 0.1
# Finger armature: with the 15 g fingers, kv = 100 and implicitfast, the constraint solver sees
# the (explicit) damping force as already stopping the finger and applies no contact force.
FINGER_ARMATURE = 0.1

WHITE = (0.93, 0.93, 0.93, 1.0)
DARK = (0.22, 0.22, 0.24, 1.0)

BOX_PADS = ("left_pad", "right_pad")  # the URDF's rubber tips: the contact pads by default
CAPSULE_PADS = ("left_cpad", "right_cpad")  # the contact pads of a stiff-grip model
# Stiff pair contacts of a stiff-grip model (Menagerie's MJX Panda pad values): with MuJoCo's
# default (0.02, 1) the fingers' 30-100 N PD push sinks through a 2 cm peg.
STIFF_CONTACT = {"solref": (0.01, 1.0), "solimp": (0.99, 0.995, 0.001, 0.5, 2.0)}
# Joint armature of a stiff-grip model, >= sim_dt * kv (0.5): under implicitfast the PD
# damping kv=100 acts on an effective inertia M + dt kv, so without armature a light finger or
# wrist gets constraint forces sized for its tiny M and presses through contacts and its own
# joint limits.
STIFF_ARMATURE = 0.5


def _read_stl(path: Path) -> np.ndarray:
    """Vertices (n, 3) of a binary STL file."""
    raw = path.read_bytes()
    count = int(np.frombuffer(raw[80:84], np.uint32)[0])
    if len(raw) != 84 + 50 * count:
        raise ValueError(f"{path} is not a binary STL file")
    rec = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    tris = np.frombuffer(raw[84:], rec, count=count)
    return np.unique(tris["v"].reshape(-1, 3).astype(np.float64), axis=0)


def _rpy_quat(rpy) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed XYZ) to a MuJoCo wxyz quaternion."""
    quats = []
    for angle, axis in zip(rpy, np.eye(3), strict=True):
        q = np.zeros(4)
        mujoco.mju_axisAngle2Quat(q, axis, float(angle))
        quats.append(q)
    out, tmp = np.zeros(4), np.zeros(4)
    mujoco.mju_mulQuat(tmp, quats[2], quats[1])  # R = Rz Ry Rx
    mujoco.mju_mulQuat(out, tmp, quats[0])
    return out


def _floats(text: str | None, default=(0.0, 0.0, 0.0)) -> tuple[float, ...]:
    return tuple(float(x) for x in text.split()) if text else tuple(default)


def _fit_capsule(verts: np.ndarray) -> tuple[np.ndarray, float]:
    """A capsule (fromto, radius) along the vertices' principal axis covering most of them."""
    centre = verts.mean(axis=0)
    rel = verts - centre
    axis = np.linalg.svd(rel, full_matrices=False)[2][0]
    t = rel @ axis
    radial = np.linalg.norm(rel - np.outer(t, axis), axis=1)
    radius = float(np.quantile(radial, 0.8))
    lo, hi = t.min() + radius, t.max() - radius
    if hi < lo:
        lo = hi = 0.5 * (t.min() + t.max())
    return np.concatenate([centre + lo * axis, centre + hi * axis]), radius


def _urdf_tree(urdf: Path):
    root = ET.parse(urdf).getroot()
    links = {ln.get("name"): ln for ln in root.findall("link")}
    joints = {}
    for jn in root.findall("joint"):
        joints[jn.find("child").get("link")] = jn
    return links, joints


def _set_inertial(body, link) -> None:
    inertial = link.find("inertial")
    mass = float(inertial.find("mass").get("value"))
    if mass <= 0:
        return
    origin = inertial.find("origin")
    i = inertial.find("inertia").attrib
    body.mass = mass
    body.ipos = _floats(origin.get("xyz") if origin is not None else None)
    body.fullinertia = [float(i[k]) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")]
    body.explicitinertial = True


def _build_panda_xml() -> str:
    """Build the Panda MJCF text from example-robot-data (needs the package)."""
    pkg = cache.example_robot_data_dir() / "panda_description"
    links, joints = _urdf_tree(pkg / "urdf" / "panda.urdf")
    meshes = pkg / "meshes" / "collision"
    spec = mujoco.MjSpec()
    spec.modelname = "panda"
    spec.compiler.degree = False

    body = spec.worldbody.add_body(name="panda_link0", gravcomp=1.0)
    _set_inertial(body, links["panda_link0"])
    _add_link_visual(body, _read_stl(meshes / "link0.stl"), "panda_link0", ring=False)
    for i in range(1, 8):
        name = f"panda_link{i}"
        jn = joints[name]
        origin = jn.find("origin")
        child = body.add_body(
            name=name,
            pos=_floats(origin.get("xyz")),
            quat=_rpy_quat(_floats(origin.get("rpy"))),
            gravcomp=1.0,
        )
        _set_inertial(child, links[name])
        lim = jn.find("limit")
        child.add_joint(
            name=jn.get("name"),
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=(0.0, 0.0, 1.0),
            range=(float(lim.get("lower")), float(lim.get("upper"))),
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            damping=float(jn.find("dynamics").get("damping")),
            armature=ARM_ARMATURE,
        )
        _add_link_visual(child, _read_stl(meshes / f"link{i}.stl"), name, ring=True)
        body = child

    # link8 (+0.107 m) and the -pi/4 hand joint are fixed: fold them into the hand body.
    hand = body.add_body(
        name="panda_hand",
        pos=(0.0, 0.0, 0.107),
        quat=_rpy_quat((0, 0, -math.pi / 4)),
        gravcomp=1.0,
    )
    _set_inertial(hand, links["panda_hand"])
    hv = _read_stl(meshes / "hand.stl")
    lo, hi = hv.min(axis=0), hv.max(axis=0)
    hand.add_geom(
        name="hand_visual",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=(hi - lo) / 2,
        pos=(hi + lo) / 2,
        rgba=DARK,
        group=2,
        **VISUAL_BITS,
    )
    hand.add_geom(
        name="hand_capsule",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        size=(0.03, 0, 0),
        fromto=(0.0, -0.075, 0.03, 0.0, 0.075, 0.03),
        group=3,
        condim=3,
        friction=(FINGER_FRICTION, 0.005, 0.0001),
        **HAND_BITS,
    )
    hand.add_site(name="tcp", pos=(0.0, 0.0, TCP_OFFSET), size=(0.005, 0, 0), group=4)
    for side, jname, sign in (("left", FINGER_JOINTS[0], 1.0), ("right", FINGER_JOINTS[1], -1.0)):
        lname = f"panda_{side}finger"
        jn = joints[lname]
        finger = hand.add_body(name=lname, pos=_floats(jn.find("origin").get("xyz")), gravcomp=1.0)
        _set_inertial(finger, links[lname])
        lim = jn.find("limit")
        finger.add_joint(
            name=jname,
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=(0.0, sign, 0.0),
            range=(float(lim.get("lower")), float(lim.get("upper"))),
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            damping=float(jn.find("dynamics").get("damping")),
            armature=FINGER_ARMATURE,
        )
        boxes = links[lname].findall("collision")
        for k, col in enumerate(boxes):
            origin = col.find("origin")
            size = np.asarray(_floats(col.find("geometry/box").get("size"))) / 2
            kw = {
                "type": mujoco.mjtGeom.mjGEOM_BOX,
                "size": size,
                "pos": _floats(origin.get("xyz")),
                "quat": _rpy_quat(_floats(origin.get("rpy"))),
            }
            finger.add_geom(
                name=f"{side}_finger_visual{k}", rgba=DARK, group=2, **VISUAL_BITS, **kw
            )
            if k == len(boxes) - 1:  # the rubber tip is the grasping pad
                finger.add_geom(
                    name=f"{side}_pad",
                    group=3,
                    condim=3,
                    friction=(FINGER_FRICTION, 0.005, 0.0001),
                    **ROBOT_BITS,
                    **kw,
                )

    for jname in JOINTS:
        act = spec.add_actuator(name=jname.replace("panda_", "act_"), target=jname)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_position(kp=KP, kv=KV)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = (-FORCE_LIMIT, FORCE_LIMIT)
        if jname in FINGER_JOINTS:
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = (GRIPPER_LOW, GRIPPER_HIGH)
        else:
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    spec.compile()  # validate before caching
    return spec.to_xml()


def _add_link_visual(body, verts: np.ndarray, name: str, ring: bool) -> None:
    fromto, radius = _fit_capsule(verts)
    body.add_geom(
        name=f"{name}_visual",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        size=(radius, 0, 0),
        fromto=fromto,
        rgba=WHITE,
        group=2,
        **VISUAL_BITS,
    )
    if ring:  # a dark band at the joint axis, the Panda's joint seam
        near = verts[np.linalg.norm(verts[:, :2], axis=1) < 0.08]
        r = float(np.quantile(np.linalg.norm(near[:, :2], axis=1), 0.9)) if len(near) else radius
        body.add_geom(
            name=f"{name}_ring",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=(r + 0.002, 0.012, 0),
            rgba=DARK,
            group=2,
            **VISUAL_BITS,
        )


# Everything the cached MJCF depends on: this module's source and the constants it imports.
PANDA_KEY = cache.source_key(
    "panda",
    sys.modules[__name__],
    FINGER_FRICTION,
    FINGER_JOINTS,
    GRIPPER_HIGH,
    GRIPPER_LOW,
    JOINTS,
    TCP_OFFSET,
    HAND_BITS,
    ROBOT_BITS,
    VISUAL_BITS,
)


def panda_mjcf() -> str:
    """The cached Panda MJCF text (built from example-robot-data on a cache miss)."""
    return cache.cached_xml(PANDA_KEY, _build_panda_xml)


def new_panda_spec(pos=BASE_POS, *, stiff_grip: bool = False, **solver) -> mujoco.MjSpec:
    """A task spec that starts as the Panda (base at ``pos``) with the tasks' solver options.

    Building on the robot spec (rather than attaching it to a scene spec) keeps the original
    names without MjSpec's empty-prefix attach warning. ``solver`` goes to ``scene.set_solver``.
    ``stiff_grip`` adds the capsule pads and the stiff armature (see the module docstring).
    """
    from rzjax.tasks.scene import set_solver

    spec = mujoco.MjSpec.from_string(panda_mjcf())
    spec.modelname = "task"
    spec.body("panda_link0").pos = tuple(float(x) for x in pos)
    set_solver(spec, **solver)
    if stiff_grip:
        add_capsule_pads(spec)
        stiffen_joints(spec)
    return spec


def contact_pads(stiff_grip: bool) -> tuple[str, str]:
    """Names of the (left, right) geoms that make the fingers' contacts."""
    return CAPSULE_PADS if stiff_grip else BOX_PADS


def stiffen_joints(spec: mujoco.MjSpec, armature: float = STIFF_ARMATURE) -> None:
    """Give every Panda joint ``armature`` so contacts hold against its implicit PD damping."""
    for name in JOINTS:
        spec.joint(name).armature = armature


def add_capsule_pads(spec: mujoco.MjSpec) -> tuple[str, str]:
    """Add a capsule contact pad inside each finger's rubber tip; returns their geom names.

    The capsule runs along the finger's x (across the tip), its inner surface flush with the
    box pad's. Capsule-box contacts are analytic in MJX; the box-box pad contact let a
    squeezed peg be ejected there. The capsules collide only through the task's pairs.
    """
    for name, side, sign in zip(CAPSULE_PADS, ("left", "right"), (1.0, -1.0), strict=True):
        pad = spec.geom(f"{side}_pad")
        y, z = sign * 0.0076, float(pad.pos[2])
        spec.body(f"panda_{side}finger").add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=(0.0076, 0.0, 0.0),
            fromto=(-0.008, y, z, 0.008, y, z),
            group=3,
            rgba=(0, 0, 0, 0),
            density=0.0,
            friction=(FINGER_FRICTION, 0.005, 0.0001),
            **VISUAL_BITS,
        )
    return CAPSULE_PADS
