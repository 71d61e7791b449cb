"""OpenCabinetDrawer-v1 in MJX, re-expressed with a Panda and a procedural cabinet.

**Deviation (for the README): a different robot and different cabinets.** ManiSkill's task
(``open_cabinet_drawer.py``) drives a Fetch mobile manipulator to one of 25 downloaded
PartNet-Mobility cabinets. Here the fixed Panda of the table tasks stands at ManiSkill's Panda
base pose (-0.615, 0, 0) on the floor (z = 0, no table) with the ``panda`` rest keyframe
(joint 7 = +pi/4) and N(0, 0.02) arm noise, and the cabinet is procedural: a static carcass of
box walls with a lower fixed front, one drawer (front panel, sides, bottom, back) on a slide
joint of range [0, travel] (closed = 0, damping 10 N s/m, so the drawer does not coast open
when knocked: uniform random actions do not open it) and a vertical bar handle on 5 cm
standoffs whose centre is the reward's handle point. The carcass stands on locked planar joints
(x, y, yaw: armature and damping 1e4, because MJX 3.17 does not move a mocap body's children),
so every reset places the cabinet anew; MJX has one model per program, so the cabinet's *sizes*
and the drawer travel are config fields (``sample_geometry(seed)`` draws them from the ranges):

* depth U(0.35, 0.5) m, width U(0.45, 0.7) m, height U(0.45, 0.65) m, drawer front height
  U(0.12, 0.2) m, travel U(0.2, min(0.32, depth - 0.08)) m; defaults 0.42 x 0.56 x 0.55 m,
  0.16 m drawer, 0.26 m travel.

Per reset (the analogue of ManiSkill's polar Fetch placement, scaled to a fixed Panda): cabinet
yaw ~ U(-0.1 pi, 0.1 pi) about the handle, closed-drawer handle position x ~ base + U(0.52, 0.62)
m, y ~ U(-0.12, 0.12) m; the handle height follows from the cabinet size. Two seeds therefore
show the cabinet at visibly different places and angles.

Success (ManiSkill's code, not its docstring): q >= 0.75 travel and the drawer's linear speed
<= 0.1 m/s (its angular speed is 0: the carcass is static and the drawer only slides).
Dense reward (ManiSkill's, maximum 5, ``reward`` = dense / 5), with the Panda TCP (finger
midpoint) in place of Fetch's ``gripper_link``: d = |tcp - handle|, left = (0.75 travel - q) /
(0.75 travel); reach = 1 - tanh(5 d), or 2 once left < 0.999; open = 2 (1 - left), or 3 once open
enough; dense = reach + open, or 5 on success.

Observation (32): Panda qpos 9, qvel 9, tcp_pose 7, handle - tcp 3, drawer q 1, handle pos 3
(ManiSkill's extras in its order; Fetch's 15 + 15 joints become the Panda's 9 + 9).

Contacts are explicit pairs only: a capsule pad in each finger tip against the handle bar and the
drawer front (friction 1.5, the average of the finger's 2.0 and the cabinet's 1.0; stiff solref
0.01 and Panda joint armature 0.5: the stiff-grip Panda of ``panda.mjcf``). Physics step 0.005 s
(10 substeps per 0.05 s control step). ``progress`` = q / (0.75 travel), clipped to [0, 1]: the
opening that ManiSkill's success asks for counts as complete, so progress 1 is success (minus
the drawer's speed test), as the completion-sense benchmark's 100 % keyframe needs.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax import math as bm
from brax.envs.base import State
from mujoco import mjx

from rzjax import validate
from rzjax.tasks import open_drawer_oracle, scene
from rzjax.tasks.base import Oracle
from rzjax.tasks.panda import robot
from rzjax.tasks.panda.pose import yaw_quat
from rzjax.tasks.panda.task import PandaConfig, PandaTask
from rzjax.tasks.scene import pair_friction

CARCASS_RGBA = (0.55, 0.38, 0.24, 1.0)  # walnut
FRONT_RGBA = (0.80, 0.66, 0.47, 1.0)  # lighter oak drawer front
HANDLE_RGBA = (0.15, 0.15, 0.17, 1.0)
WALL = 0.018  # carcass wall / drawer panel thickness
GAP = 0.004  # clearance between the drawer front and the carcass
HANDLE_STANDOFF = 0.05  # handle bar centre in front of the drawer front
HANDLE_HALF = (0.012, 0.012)  # bar half-sizes in depth and width; its half-height scales
CABINET_FRICTION = 1.0
PAD_FRICTION = pair_friction(robot.FINGER_FRICTION, CABINET_FRICTION)
MIN_OPEN_FRAC = 0.75
CABINET_LOCK = 1e4  # armature and damping of the carcass placement joints (float32-safe)

__all__ = ["OpenDrawer", "OpenDrawerConfig", "drawer_terms", "sample_geometry"]


@dataclasses.dataclass(frozen=True)
class OpenDrawerConfig(PandaConfig):
    """OpenCabinetDrawer-v1 with the Panda; cabinet geometry fixed per instance. MJX solver:
    ``PandaConfig``'s defaults (0.005 s steps, 4 Newton iterations)."""

    episode_length: int = 100
    cabinet_size: tuple[float, float, float] = (0.42, 0.56, 0.55)  # depth, width, height
    drawer_height: float = 0.16  # height of the drawer front
    drawer_travel: float = 0.26
    # Viscous damping, so a knocked drawer stops within a few cm instead of coasting open (as at
    # 1 N s/m, where random actions open it now and then) while the scripted pull still opens
    # it. Dry friction instead (``drawer_frictionloss``) also stops it but makes the grip slip.
    drawer_damping: float = 10.0
    drawer_frictionloss: float = 0.0  # dry friction of the slide (N)
    drawer_mass: float = 1.5
    robot_init_qpos_noise: float = 0.02
    handle_dx_range: tuple[float, float] = (0.52, 0.62)  # handle x minus the robot base x
    handle_y_range: tuple[float, float] = (-0.12, 0.12)
    yaw_range: tuple[float, float] = (-0.1 * math.pi, 0.1 * math.pi)

    RULES = {
        "cabinet_size": validate.each(validate.above(0)),  # and the box below
        "drawer_height": validate.above(0),
        "drawer_travel": validate.above(0),
        "drawer_damping": validate.at_least(0),
        "drawer_frictionloss": validate.at_least(0),
        "drawer_mass": validate.above(0),
        "robot_init_qpos_noise": validate.at_least(0),
        "handle_dx_range": validate.ORDERED,
        "handle_y_range": validate.ORDERED,
        "yaw_range": validate.ORDERED,
    }

    def __post_init__(self):
        super().__post_init__()
        depth, width, height = self.cabinet_size
        if not (0.2 <= depth <= 0.8 and 0.3 <= width <= 1.0 and 0.3 <= height <= 1.0):
            validate.fail(self, "cabinet_size",
                          "must be (depth, width, height) in ([0.2, 0.8], [0.3, 1], [0.3, 1]) m")
        if not 0.06 <= self.drawer_height <= height - 4 * WALL:
            validate.fail(self, "drawer_height",
                          f"must be in [0.06, {height - 4 * WALL:g}] for this cabinet height")
        if not 0.05 <= self.drawer_travel <= depth - 0.06:
            validate.fail(self, "drawer_travel",
                          f"must be in [0.05, {depth - 0.06:g}] for this cabinet depth")


def sample_geometry(seed: int) -> dict:
    """A random cabinet from the documented ranges, as ``make`` overrides (host, numpy)."""
    rng = np.random.default_rng(seed)
    depth = float(rng.uniform(0.35, 0.5))
    size = (depth, float(rng.uniform(0.45, 0.7)), float(rng.uniform(0.45, 0.65)))
    travel = float(rng.uniform(0.2, min(0.32, depth - 0.08)))
    return {"cabinet_size": size, "drawer_height": float(rng.uniform(0.12, 0.2)),
            "drawer_travel": travel}


def drawer_layout(cfg: OpenDrawerConfig) -> dict:
    """Cabinet-frame layout (x into the cabinet from its front face, z up from the floor)."""
    depth, width, height = cfg.cabinet_size
    dz = height - WALL - GAP - cfg.drawer_height / 2  # drawer centre height
    handle = (-WALL - HANDLE_STANDOFF, 0.0, dz)
    return {"depth": depth, "width": width, "height": height, "drawer_z": dz, "handle": handle}


def drawer_terms(tcp_pos, handle_pos, q, qdot, travel):
    """ManiSkill's reward terms and success from the TCP, handle and drawer joint (pure)."""
    target = MIN_OPEN_FRAC * travel
    d = jnp.linalg.norm(tcp_pos - handle_pos)
    left = (target - q) / target
    open_enough = q >= target
    success = open_enough & (jnp.abs(qdot) <= 0.1)
    reach = jnp.where(left < 0.999, 2.0, 1.0 - jnp.tanh(5.0 * d))
    opened = jnp.where(open_enough, 3.0, 2.0 * (1.0 - left))
    dense = jnp.where(success, 5.0, reach + opened)
    return {"reach": reach, "open": opened, "success": success, "dense": dense}


class OpenDrawer(PandaTask):
    """OpenCabinetDrawer-v1 (Panda, procedural cabinet): pull the drawer open (100 steps)."""

    name = "open_drawer"
    goal = "The cabinet drawer is fully open"
    camera = "render_camera"
    config_class = OpenDrawerConfig
    reward_terms = ("reach", "open")
    max_dense = 5.0
    stiff_grip = True

    def __init__(self, config: OpenDrawerConfig = OpenDrawerConfig()):
        super().__init__(config)
        m = self._mj_model
        self.cab_qpos = int(m.jnt_qposadr[m.joint("cab_x").id])  # x, y, yaw are consecutive
        joint = m.joint("drawer_slide").id
        self.drawer_qpos = int(m.jnt_qposadr[joint])
        self.drawer_dof = int(m.jnt_dofadr[joint])
        self.handle_site = m.site("handle").id
        self.layout = drawer_layout(config)

    # -- model -----------------------------------------------------------------------------
    def _build_mj_model(self) -> mujoco.MjModel:
        c: OpenDrawerConfig = self._config
        lay = drawer_layout(c)
        depth, width, height, dz = lay["depth"], lay["width"], lay["height"], lay["drawer_z"]
        spec = self._new_spec()
        scene.add_table_scene(spec, table=False)
        box = mujoco.mjtGeom.mjGEOM_BOX
        # MJX (3.17) does not carry a mocap body's pose to its child bodies, so the carcass is
        # placed by planar joints that are effectively locked (huge armature and damping).
        cab = spec.worldbody.add_body(name="cabinet", pos=(0.0, 0.0, 0.0))
        for jn, jt, ax in (("cab_x", mujoco.mjtJoint.mjJNT_SLIDE, (1, 0, 0)),
                           ("cab_y", mujoco.mjtJoint.mjJNT_SLIDE, (0, 1, 0)),
                           ("cab_yaw", mujoco.mjtJoint.mjJNT_HINGE, (0, 0, 1))):
            cab.add_joint(name=jn, type=jt, axis=ax, armature=CABINET_LOCK,
                          damping=CABINET_LOCK)
        cab.mass, cab.inertia = 20.0, (1.0, 1.0, 1.0)
        cab.ipos, cab.iquat = (depth / 2, 0.0, height / 2), (1.0, 0.0, 0.0, 0.0)
        cab.explicitinertial = True
        w2, h2, d2, t2 = width / 2, height / 2, depth / 2, WALL / 2
        slot_bottom = dz - c.drawer_height / 2 - GAP
        carcass = {
            "side_left": ((d2, t2, h2), (d2, w2 - t2, h2)),
            "side_right": ((d2, t2, h2), (d2, -w2 + t2, h2)),
            "top": ((d2, w2, t2), (d2, 0.0, height - t2)),
            "back": ((t2, w2, h2), (depth - t2, 0.0, h2)),
            "shelf": ((d2, w2 - WALL, t2), (d2, 0.0, slot_bottom - t2)),
            "lower_front": ((t2, w2 - WALL, (slot_bottom - WALL) / 2),
                            (t2, 0.0, (slot_bottom - WALL) / 2)),
        }
        for nm, (size, pos) in carcass.items():
            rgba = FRONT_RGBA if nm == "lower_front" else CARCASS_RGBA
            cab.add_geom(name=f"cab_{nm}", type=box, size=size, pos=pos, rgba=rgba)
        drawer = cab.add_body(name="drawer", pos=(0.0, 0.0, dz))
        drawer.add_joint(name="drawer_slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=(-1, 0, 0),
                         range=(0.0, c.drawer_travel), limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                         damping=c.drawer_damping, frictionloss=c.drawer_frictionloss)
        drawer.mass = c.drawer_mass
        drawer.inertia = (0.05, 0.05, 0.05)
        drawer.ipos, drawer.iquat = (depth / 2, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)
        drawer.explicitinertial = True
        fw, fh = w2 - WALL - GAP, c.drawer_height / 2
        inner = depth - 2 * WALL  # drawer box depth behind its front
        parts = {
            "front": ((t2, fw, fh), (-t2, 0.0, 0.0), FRONT_RGBA),
            "bottom": ((inner / 2, fw - WALL, t2), (inner / 2, 0.0, -fh + t2), CARCASS_RGBA),
            "dside_left": ((inner / 2, t2, fh * 0.8), (inner / 2, fw - WALL - t2, -fh * 0.2),
                           CARCASS_RGBA),
            "dside_right": ((inner / 2, t2, fh * 0.8), (inner / 2, -fw + WALL + t2, -fh * 0.2),
                            CARCASS_RGBA),
            "dback": ((t2, fw - WALL, fh * 0.8), (inner - t2, 0.0, -fh * 0.2), CARCASS_RGBA),
        }
        for nm, (size, pos, rgba) in parts.items():
            drawer.add_geom(name=f"drawer_{nm}", type=box, size=size, pos=pos, rgba=rgba,
                            density=0.0)
        # A vertical bar: the Panda grasps it with its fingers closing horizontally.
        hx, hz = -WALL - HANDLE_STANDOFF, 0.35 * c.drawer_height
        drawer.add_geom(name="handle", type=box, size=(*HANDLE_HALF, hz), pos=(hx, 0.0, 0.0),
                        rgba=HANDLE_RGBA, density=0.0)
        for k, z in enumerate((-0.8 * hz, 0.8 * hz)):
            drawer.add_geom(name=f"handle_post{k}", type=box, size=(HANDLE_STANDOFF / 2, 0.006,
                            0.006), pos=(-WALL - HANDLE_STANDOFF / 2, 0.0, z), rgba=HANDLE_RGBA,
                            density=0.0)
        drawer.add_site(name="handle", pos=(hx, 0.0, 0.0), size=(0.005, 0, 0), group=4)
        scene.add_camera(spec, "render_camera", (-1.1, -0.9, 1.1), (-0.2, 0.05, 0.3), 1.0)

        self._set_contacts(spec, [(pad, obj, PAD_FRICTION) for pad in self.pad_names
                                  for obj in ("handle", "drawer_front")])
        return spec.compile()

    # -- reset -------------------------------------------------------------------------------
    def cabinet_pose(self, rng: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Sample the cabinet's (pos, yaw quat) so that the closed handle lands in the ranges."""
        c: OpenDrawerConfig = self._config
        k_dx, k_y, k_yaw = jax.random.split(rng, 3)
        dx = jax.random.uniform(k_dx, (), minval=c.handle_dx_range[0], maxval=c.handle_dx_range[1])
        y = jax.random.uniform(k_y, (), minval=c.handle_y_range[0], maxval=c.handle_y_range[1])
        yaw = jax.random.uniform(k_yaw, (), minval=c.yaw_range[0], maxval=c.yaw_range[1])
        quat = yaw_quat(yaw)
        handle_local = jnp.asarray(self.layout["handle"], jnp.float32)
        handle_world = jnp.stack([robot.BASE_POS[0] + dx, y, handle_local[2]])
        pos = handle_world - bm.rotate(handle_local, quat)
        return pos, quat

    def _sample(self, rng: jax.Array) -> mjx.Data:
        """Closed drawer, cabinet placed at random, Panda at rest with noise."""
        c: OpenDrawerConfig = self._config
        k_robot, k_cab = jax.random.split(rng)
        robot_q = robot.rest_qpos(k_robot, c.robot_init_qpos_noise, j7=math.pi / 4)
        cab_pos, cab_quat = self.cabinet_pose(k_cab)
        qpos = jnp.asarray(self._mj_model.qpos0, jnp.float32)
        qpos = qpos.at[jnp.asarray(self.idx.qpos)].set(robot_q).at[self.drawer_qpos].set(0.0)
        yaw = 2.0 * jnp.arctan2(cab_quat[3], cab_quat[0])
        qpos = qpos.at[self.cab_qpos:self.cab_qpos + 3].set(jnp.stack([cab_pos[0], cab_pos[1],
                                                                         yaw]))
        return self._initial_data(qpos)

    def make_oracle(self) -> Oracle:
        """The scripted solver (``rzjax.tasks.open_drawer_oracle``)."""
        return open_drawer_oracle.oracle(self)

    # -- task quantities ---------------------------------------------------------------------
    def drawer_state(self, data: mjx.Data) -> dict:
        """Drawer joint q, q-dot, handle position, slide direction (world) and TCP position."""
        yaw = data.qpos[self.cab_qpos + 2]
        return {
            "q": data.qpos[self.drawer_qpos],
            "qdot": data.qvel[self.drawer_dof],
            "handle_pos": data.site_xpos[self.handle_site],
            "slide_dir": jnp.stack([-jnp.cos(yaw), -jnp.sin(yaw), 0.0 * yaw]),
            "tcp_pos": data.site_xpos[self.idx.tcp_site],
        }

    def terms(self, data: mjx.Data) -> dict:
        """Reward terms and success for ``data``."""
        s = self.drawer_state(data)
        terms = drawer_terms(s["tcp_pos"], s["handle_pos"], s["q"], s["qdot"],
                             self._config.drawer_travel)
        return {**terms, "fail": jnp.asarray(False)}

    def _extra_obs(self, data: mjx.Data) -> jax.Array:
        s = self.drawer_state(data)
        return jnp.concatenate([s["handle_pos"] - s["tcp_pos"], s["q"][None], s["handle_pos"]])

    def progress(self, state: State) -> jax.Array:
        """Opening toward the success threshold, q / (0.75 travel), clipped to [0, 1]."""
        q = state.pipeline_state.qpos[self.drawer_qpos]
        target = MIN_OPEN_FRAC * self._config.drawer_travel
        return jnp.clip(q / target, 0.0, 1.0).astype(jnp.float32)
