"""PegInsertionSide-v1 in MJX: pick up a square peg and push it sideways into a box's hole.

Scene (ManiSkill's ``peg_insertion_side.py``): ManiSkill's table scene, the ``panda_wristcam`` rest
pose (joint 7 = -pi/4, arm noise N(0, 0.02)), a dynamic box peg of half-sizes (L, r, r) with a red
head (+x half) and a white tail, and a kinematic yellow box of half-size L built from four walls
around a square through-hole of half-width r + clearance, whose axis is the box's local +x and
whose centre sits at (c_y, c_z).

Per reset: peg xy ~ U([-0.1, 0.1] x [-0.3, 0]), z = r, yaw ~ U[pi/2 - pi/3, pi/2 + pi/3];
box (a mocap body) xy ~ U([-0.05, 0.05] x [0.2, 0.4]), z = L, yaw ~ U[pi/2 - pi/8, pi/2 + pi/8].

Success, dense reward (maximum 10, ``normalized`` = dense / 10) and the 43-D observation
(9 qpos, 9 qvel, tcp_pose 7, peg_pose 7, peg_half_size 3, box_hole_pose 7, hole radius 1)
follow ManiSkill exactly, see ``peg_terms``.

Deviations from ManiSkill (documented for the README):

* **One peg geometry per task instance.** ManiSkill samples L ~ U(0.085, 0.125),
  r ~ U(0.015, 0.025) and the hole offset c = 0.5 (L - r) U(-1, 1)^2 once per parallel env.
  MJX compiles one model, so L, r and c are config fields (defaults: the middle of the ranges,
  a centred hole); ``sample_geometry(seed)`` draws ManiSkill's distribution as overrides for
  ``make("peg_insertion", **overrides)``. Peg and box poses are still sampled every reset.
* **Grasp test.** ManiSkill's ``is_grasping(peg, max_angle=20)`` (``PandaTask.is_grasping``)
  on the capsule pads: each pad's MJX contact force from the peg >= 0.5 N, within 20 degrees of
  that finger's opening direction.
* **Contacts** are explicit pairs only: pads-peg, peg-4 walls, peg-table, pads-table (the pads
  are capsules inside the fingers' rubber-tip boxes, ``mjcf.add_capsule_pads``); the hand
  and arm pass through the peg and box (ManiSkill's arm meshes rarely touch them). Pair
  friction is the average of both materials (PhysX's combine rule): pads-peg 1.15, peg-box and
  peg-table 0.3.
* **Physics step** 0.005 s (10 substeps per 0.05 s control step, implicitfast, 8 Newton
  iterations) instead of PhysX's 0.01 s; the peg is a box-box contact with 3 mm clearance.
  Pair contacts use solref 0.01 / solimp 0.99-0.995 and every Panda joint gets armature 0.5
  (the stiff-grip Panda of ``panda.mjcf``): with MuJoCo's defaults the fingers' PD push sank
  through the peg.

``progress`` = 0.5 approach + 0.5 depth: approach = 1 - |head - hole entrance| / 0.5 m
(clipped, 1 once inside), depth = how far the head is between the entrance (0) and the success
depth 1.5 cm before the hole centre (1), counted only while the head is inside the hole's square.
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
from rzjax.tasks import peg_insertion_oracle, scene
from rzjax.tasks.base import Oracle
from rzjax.tasks.panda import robot
from rzjax.tasks.panda.pose import yaw_quat
from rzjax.tasks.panda.task import PandaConfig, PandaTask
from rzjax.tasks.scene import pair_friction

HEAD_RGBA = (0.843, 0.173, 0.094, 1.0)  # #EC7357 linearised as ManiSkill's hex2rgba does.
TAIL_RGBA = (0.851, 0.924, 0.949, 1.0)  # #EDF6F9
BOX_RGBA = (1.0, 0.652, 0.255, 1.0)  # #FFD289
DENSITY = 1000.0
PAD_PEG_FRICTION = pair_friction(robot.FINGER_FRICTION, scene.DEFAULT_FRICTION)
APPROACH_SCALE = 0.5  # metres of head-to-entrance distance that count as zero approach

__all__ = ["PegInsertion", "PegInsertionConfig", "box_walls", "peg_terms", "sample_geometry"]


@dataclasses.dataclass(frozen=True)
class PegInsertionConfig(PandaConfig):
    """PegInsertionSide-v1 constants (ManiSkill's ``peg_insertion_side.py``), one geometry."""

    episode_length: int = 100
    # 10 substeps: at sim_dt 0.01 (half the physics cost) the squeezed peg slips out of the
    # grasp or the physics goes NaN in most scripted insertions.
    sim_dt: float = 0.005
    # 8 Newton iterations (MJX ALOHA scenes use 8-10): with 4 the squeezed peg's contacts
    # do not converge and the peg is launched out of the grasp.
    solver_iterations: int = 8
    peg_half_length: float = 0.105  # L; ManiSkill draws U(0.085, 0.125) per env
    peg_half_width: float = 0.02  # r; ManiSkill draws U(0.015, 0.025) per env
    hole_offset: tuple[float, float] = (0.0, 0.0)  # (c_y, c_z) in the box frame
    clearance: float = 0.003
    robot_init_qpos_noise: float = 0.02
    peg_xy_low: tuple[float, float] = (-0.1, -0.3)
    peg_xy_high: tuple[float, float] = (0.1, 0.0)
    peg_yaw_range: tuple[float, float] = (math.pi / 2 - math.pi / 3, math.pi / 2 + math.pi / 3)
    box_xy_low: tuple[float, float] = (-0.05, 0.2)
    box_xy_high: tuple[float, float] = (0.05, 0.4)
    box_yaw_range: tuple[float, float] = (math.pi / 2 - math.pi / 8, math.pi / 2 + math.pi / 8)

    RULES = {
        "peg_half_length": validate.above(0),
        "peg_half_width": validate.above(0),
        "hole_offset": validate.ANY,  # checked against the peg's size below
        "clearance": validate.at_least(0),
        "robot_init_qpos_noise": validate.at_least(0),
        "peg_xy_low": validate.ANY,  # a corner; the pair is checked below
        "peg_xy_high": validate.ANY,
        "peg_yaw_range": validate.ORDERED,
        "box_xy_low": validate.ANY,
        "box_xy_high": validate.ANY,
        "box_yaw_range": validate.ORDERED,
    }

    def __post_init__(self):
        super().__post_init__()
        for low, high in (("peg_xy_low", "peg_xy_high"), ("box_xy_low", "box_xy_high")):
            if not all(a <= b for a, b in zip(getattr(self, low), getattr(self, high),
                                              strict=True)):
                validate.fail(self, high, f"must be >= {low}={getattr(self, low)} in x and y")
        length, r = self.peg_half_length, self.peg_half_width
        if not 0.0 < r + self.clearance < length:
            validate.fail(self, "clearance", f"must keep peg_half_width + clearance below "
                          f"peg_half_length={length} (peg_half_width={r})")
        bound = 0.5 * (length - r)
        if any(abs(c) > bound + 1e-9 for c in self.hole_offset):
            validate.fail(self, "hole_offset", f"must be 2 values within +-{bound:.4f}")


def sample_geometry(seed: int) -> dict:
    """ManiSkill's per-env peg geometry draw, as ``make`` overrides (host, numpy)."""
    rng = np.random.default_rng(seed)
    length = float(rng.uniform(0.085, 0.125))
    r = float(rng.uniform(0.015, 0.025))
    c = 0.5 * (length - r) * rng.uniform(-1, 1, size=2)
    return {"peg_half_length": length, "peg_half_width": r,
            "hole_offset": (float(c[0]), float(c[1]))}


def box_walls(length: float, r: float, clearance: float, c_y: float, c_z: float):
    """The four walls ((half-size), (centre)) of the box with a square hole, box frame."""
    hole = r + clearance
    t = 0.5 * (length - hole)
    off = t + hole
    hy, hz = 0.5 * c_y, 0.5 * c_z
    return (
        ((length, t - hy, length), (0.0, off + hy, 0.0)),
        ((length, t + hy, length), (0.0, -off + hy, 0.0)),
        ((length, length, t - hz), (0.0, 0.0, off + hz)),
        ((length, length, t + hz), (0.0, 0.0, -off + hz)),
    )


def peg_terms(tcp_pos, peg_pos, peg_quat, box_pos, box_quat, grasped, length, hole_offset, hole_r):
    """ManiSkill's reward terms, success and head-in-hole position from world poses (pure).

    Returns a dict with ``reach``, ``grasp``, ``pre_insert``, ``insert`` (the weighted summands
    of the dense reward), ``success``, ``head_in_hole`` (3) and ``dense``.
    """
    head = peg_pos + bm.rotate(jnp.array([length, 0.0, 0.0]), peg_quat)
    hole_pos = box_pos + bm.rotate(jnp.concatenate([jnp.zeros(1), hole_offset]), box_quat)
    goal_pos = hole_pos - bm.rotate(jnp.array([length, 0.0, 0.0]), box_quat)
    h = bm.inv_rotate(head - hole_pos, box_quat)
    success = (h[0] >= -0.015) & (jnp.abs(h[1]) <= hole_r) & (jnp.abs(h[2]) <= hole_r)

    grasp_point = peg_pos + bm.rotate(jnp.array([-0.06, 0.0, 0.0]), peg_quat)
    reach = 1.0 - jnp.tanh(4.0 * jnp.linalg.norm(tcp_pos - grasp_point))
    g = grasped.astype(jnp.float32)
    yz_head = jnp.linalg.norm(bm.inv_rotate(head - goal_pos, box_quat)[1:])
    yz_peg = jnp.linalg.norm(bm.inv_rotate(peg_pos - goal_pos, box_quat)[1:])
    pre = 3.0 * (1.0 - jnp.tanh(0.5 * (yz_head + yz_peg) + 4.5 * jnp.maximum(yz_head, yz_peg)))
    pre_inserted = ((yz_head < 0.01) & (yz_peg < 0.01)).astype(jnp.float32)
    ins = 5.0 * (1.0 - jnp.tanh(5.0 * jnp.linalg.norm(h)))
    terms = {"reach": reach, "grasp": g, "pre_insert": pre * g, "insert": ins * g * pre_inserted}
    dense = jnp.where(success, 10.0, sum(terms.values()))
    return {**terms, "success": success, "head_in_hole": h, "dense": dense}


class PegInsertion(PandaTask):
    """PegInsertionSide-v1: insert the peg's head into the side hole of the box (100 steps)."""

    name = "peg_insertion"
    goal = "The peg is fully inserted into the hole"
    camera = "render_camera"
    config_class = PegInsertionConfig
    reward_terms = ("reach", "grasp", "pre_insert", "insert")
    grasp_test = True
    max_dense = 10.0
    stiff_grip = True

    def __init__(self, config: PegInsertionConfig = PegInsertionConfig()):
        super().__init__(config)
        m = self._mj_model
        self.peg_geom = m.geom("peg").id
        self.peg_qpos = int(m.jnt_qposadr[m.joint("peg_joint").id])
        self.peg_dof = int(m.jnt_dofadr[m.joint("peg_joint").id])
        self.box_mocap = int(m.body_mocapid[m.body("box").id])
        self.hole_site = m.site("hole").id

    # -- model -----------------------------------------------------------------------------
    def _build_mj_model(self) -> mujoco.MjModel:
        c: PegInsertionConfig = self._config
        spec = self._new_spec()
        scene.add_table_scene(spec)
        length, r = c.peg_half_length, c.peg_half_width
        peg = spec.worldbody.add_body(name="peg", pos=(0.0, -0.15, r))
        peg.add_freejoint(name="peg_joint")
        peg.mass = DENSITY * 8 * length * r * r
        peg.inertia = peg.mass / 3 * np.array([2 * r * r, length**2 + r * r, length**2 + r * r])
        peg.ipos, peg.iquat = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)
        peg.explicitinertial = True
        fr = (scene.DEFAULT_FRICTION, 0.005, 0.0001)
        peg.add_geom(name="peg", type=mujoco.mjtGeom.mjGEOM_BOX, size=(length, r, r), group=3,
                     friction=fr, density=0.0, rgba=(0, 0, 0, 0), **scene.VISUAL_BITS)
        for nm, sx, rgba in (("peg_head", 1, HEAD_RGBA), ("peg_tail", -1, TAIL_RGBA)):
            peg.add_geom(name=nm, type=mujoco.mjtGeom.mjGEOM_BOX, size=(length / 2, r, r),
                         pos=(sx * length / 2, 0, 0), rgba=rgba, density=0.0, group=0,
                         **scene.VISUAL_BITS)
        box = spec.worldbody.add_body(name="box", pos=(0.0, 0.3, length), mocap=True)
        walls = box_walls(length, r, c.clearance, *c.hole_offset)
        for k, (size, pos) in enumerate(walls):
            box.add_geom(name=f"box_wall{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=size, pos=pos,
                         rgba=BOX_RGBA, friction=fr, group=0, **scene.VISUAL_BITS)
        box.add_site(name="hole", pos=(0.0, *c.hole_offset), size=(0.005, 0, 0), group=4)
        scene.add_camera(spec, "render_camera", (0.5, -0.5, 0.8), (0.05, -0.1, 0.4), 1.0)
        scene.add_camera(spec, "base_camera", (0.0, -0.3, 0.2), (0.0, 0.0, 0.1), math.pi / 2)

        pads = self.pad_names
        pairs = [(p, "peg", PAD_PEG_FRICTION) for p in pads]
        pairs += [("peg", f"box_wall{k}", scene.DEFAULT_FRICTION) for k in range(4)]
        pairs += [("peg", "table_top", scene.DEFAULT_FRICTION)]
        pairs += [(p, "table_top", PAD_PEG_FRICTION) for p in pads]
        self._set_contacts(spec, pairs)
        return spec.compile()

    # -- reset -------------------------------------------------------------------------------
    def sample_init(self, rng: jax.Array) -> dict:
        """ManiSkill's initial distribution: robot qpos (9), peg pose (7), box pos and quat."""
        c: PegInsertionConfig = self._config
        k_robot, k_peg, k_pyaw, k_box, k_byaw = jax.random.split(rng, 5)
        robot_q = robot.rest_qpos(k_robot, c.robot_init_qpos_noise, j7=-math.pi / 4)
        peg_xy = jax.random.uniform(k_peg, (2,), minval=jnp.array(c.peg_xy_low),
                                    maxval=jnp.array(c.peg_xy_high))
        peg_yaw = jax.random.uniform(k_pyaw, (), minval=c.peg_yaw_range[0],
                                     maxval=c.peg_yaw_range[1])
        box_xy = jax.random.uniform(k_box, (2,), minval=jnp.array(c.box_xy_low),
                                    maxval=jnp.array(c.box_xy_high))
        box_yaw = jax.random.uniform(k_byaw, (), minval=c.box_yaw_range[0],
                                     maxval=c.box_yaw_range[1])
        return {
            "robot_q": robot_q,
            "peg_pose": jnp.concatenate([peg_xy, jnp.array([c.peg_half_width]),
                                         yaw_quat(peg_yaw)]),
            "box_pos": jnp.concatenate([box_xy, jnp.array([c.peg_half_length])]),
            "box_quat": yaw_quat(box_yaw),
            "peg_yaw": peg_yaw,
            "box_yaw": box_yaw,
        }

    def _sample(self, rng: jax.Array) -> mjx.Data:
        init = self.sample_init(rng)
        qpos = jnp.asarray(self._mj_model.qpos0, jnp.float32)
        qpos = qpos.at[jnp.asarray(self.idx.qpos)].set(init["robot_q"])
        qpos = qpos.at[self.peg_qpos:self.peg_qpos + 7].set(init["peg_pose"])
        return self._initial_data(qpos, mocap_pos={self.box_mocap: init["box_pos"]},
                                  mocap_quat={self.box_mocap: init["box_quat"]})

    def make_oracle(self) -> Oracle:
        """The scripted solver (``rzjax.tasks.peg_insertion_oracle``)."""
        return peg_insertion_oracle.oracle(self)

    # -- task quantities ---------------------------------------------------------------------
    def poses(self, data: mjx.Data) -> dict:
        """World poses the reward and oracle use: tcp, peg (pos, quat), box (pos, quat)."""
        q = data.qpos[self.peg_qpos:self.peg_qpos + 7]
        return {
            "tcp_pos": data.site_xpos[self.idx.tcp_site],
            "peg_pos": q[:3],
            "peg_quat": q[3:] / jnp.linalg.norm(q[3:]),
            "box_pos": data.mocap_pos[self.box_mocap],
            "box_quat": data.mocap_quat[self.box_mocap],
        }

    def terms(self, data: mjx.Data) -> dict:
        """Reward terms, success and head position in the hole frame for ``data``."""
        c: PegInsertionConfig = self._config
        p = self.poses(data)
        grasped = self.is_grasping(data, self.peg_geom, max_angle_deg=20.0)
        terms = peg_terms(p["tcp_pos"], p["peg_pos"], p["peg_quat"], p["box_pos"],
                          p["box_quat"], grasped, c.peg_half_length, jnp.asarray(c.hole_offset),
                          c.peg_half_width + c.clearance)
        return {**terms, "fail": jnp.asarray(False)}

    def _extra_obs(self, data: mjx.Data) -> jax.Array:
        c: PegInsertionConfig = self._config
        p = self.poses(data)
        return jnp.concatenate([
            p["peg_pos"], p["peg_quat"],
            jnp.array([c.peg_half_length, c.peg_half_width, c.peg_half_width]),
            data.site_xpos[self.hole_site], p["box_quat"],
            jnp.array([c.peg_half_width + c.clearance]),
        ])

    def progress(self, state: State) -> jax.Array:
        """0.5 approach (head to hole entrance) + 0.5 insertion depth, in [0, 1]."""
        c: PegInsertionConfig = self._config
        h = self.terms(state.pipeline_state)["head_in_hole"]
        length, hole_r = c.peg_half_length, c.peg_half_width + c.clearance
        inside = (jnp.abs(h[1]) <= hole_r) & (jnp.abs(h[2]) <= hole_r)
        depth = jnp.clip((h[0] + length) / (length - 0.015), 0.0, 1.0) * inside
        to_entrance = jnp.linalg.norm(h - jnp.array([-length, 0.0, 0.0]))
        approach = jnp.clip(1.0 - to_entrance / APPROACH_SCALE, 0.0, 1.0)
        approach = jnp.where(depth > 0, 1.0, approach)
        return (0.5 * approach + 0.5 * depth).astype(jnp.float32)
