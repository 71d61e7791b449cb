"""StackCube-v1 in MJX: pick the red cube and place it on the green cube (50 steps).

Scene (ManiSkill's ``stack_cube.py``): the table scene, the ``panda_wristcam`` rest pose
(joint 7 = -pi/4, arm noise N(0, 0.02)), two dynamic 4 cm cubes, red cubeA (to pick) and green
cubeB (the base). Per reset a shared offset o ~ U([-0.1, 0.1]^2) is added to A and B, each drawn
from x in [-0.1, 0.1], y in [-0.2, 0.2]; B is rejection-sampled (100 candidates) so the centres
are > 0.05857 m apart (B falls back to o when every candidate fails, as ManiSkill); z = 0.02 and
independent yaws ~ U[0, 2 pi).

Success = A on B (|dxy| <= 0.03328, |dz - 0.04| <= 0.005) and A static (|v| <= 0.01 m/s,
|w| <= 0.5 rad/s) and A not grasped (``PandaTask.is_grasping``: both pads pushed by A with
>= 0.5 N within 85 degrees of their opening directions). No fail condition; success ends the
episode only with ``terminate_on_success``.
Dense reward (maximum 8, ``reward`` = dense / 8), cases in order, later ones overwrite:
reach 2 (1 - tanh(5 |tcp - A|)); grasped: 4 + (1 - tanh(5 |A - (B + (0, 0, 0.04))|));
on B: 6 + (ungrasp + static) / 2 with ungrasp = (q_f1 + q_f2) / 0.08 if grasped else 1 and
static = 1 - tanh(10 |v_A| + |w_A|); success: 8.

Observation (48): qpos 9, qvel 9, tcp_pose 7, cubeA_pose 7, cubeB_pose 7, A - tcp, B - tcp,
B - A. The wrist camera of panda_wristcam is not modelled (state observations only).

``progress`` in [0, 1] = the stage reached plus a distance fraction within it:
0.25 (1 - |tcp - A| / |tcp - A|_0) while not grasped; 0.25 + 0.5 (1 - |A - A*| / |A - A*|_0)
while grasped, with A* = B + (0, 0, 0.04) and the start distance estimated as 0.15 m (the
lift-and-carry arc); 0.75 + 0.25 * static when A is on B but still grasped or moving; 1 on
success. |tcp - A|_0 is 0.3 m (typical rest-TCP-to-cube distance).

Physics: sim_dt 0.01 s (5 substeps), implicitfast, 10 Newton iterations, pyramidal cones
(with 4 iterations the released A-on-B stack is not converged and blows apart in about half
of the episodes; 10 pyramidal or 20 elliptic iterations are stable); explicit pairs only:
pads-A, pads-B, hand-A, hand-B, A-B, A-table, B-table,
pads-table, friction averaged as PhysX (pads-cube 1.15, cube-cube and cube-table 0.3).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx

from rzjax import validate
from rzjax.tasks import scene, stack_cube_oracle
from rzjax.tasks.base import Oracle
from rzjax.tasks.panda import robot
from rzjax.tasks.panda.pose import yaw_quat
from rzjax.tasks.panda.task import PandaCubeConfig, PandaTask
from rzjax.tasks.scene import pair_friction

RED = (1.0, 0.0, 0.0, 1.0)
GREEN = (0.0, 1.0, 0.0, 1.0)
DENSITY = 1000.0
REACH_SCALE = 0.3  # progress: TCP-to-A distance counted as "not started"
CARRY_SCALE = 0.15  # progress: A-to-target distance counted as "just grasped"

__all__ = ["StackCube", "StackCubeConfig"]


@dataclasses.dataclass(frozen=True)
class StackCubeConfig(PandaCubeConfig):
    """StackCube-v1 constants (ManiSkill's ``stack_cube.py``) and MJX solver settings."""

    episode_length: int = 50
    solver_iterations: int = 10
    ls_iterations: int = 8
    cone: str = "pyramidal"
    robot_init_qpos_noise: float = 0.02
    cube_half_size: float = 0.02
    offset_range: float = 0.1
    region_half: tuple[float, float] = (0.1, 0.2)
    cube_friction: float = scene.DEFAULT_FRICTION

    RULES = {
        "robot_init_qpos_noise": validate.at_least(0),
        "cube_half_size": validate.above(0),
        "offset_range": validate.at_least(0),
        "region_half": validate.each(validate.at_least(0)),
        "cube_friction": validate.above(0),
    }


class StackCube(PandaTask):
    """StackCube-v1: stack the red cube on the green cube (dense reward max 8, 50 steps)."""

    name = "stack_cube"
    goal = "The red cube is stacked on the green cube"
    camera = "render_camera"
    config_class = StackCubeConfig
    reward_terms = ("reach", "place", "ungrasp", "static")
    grasp_test = True
    max_dense = 8.0

    def __init__(self, config: StackCubeConfig = StackCubeConfig()):
        super().__init__(config)
        m = self._mj_model
        self.body_a, self.body_b = m.body("cubeA").id, m.body("cubeB").id
        self.geom_a = m.geom("cubeA").id
        self.qpos_a = int(m.jnt_qposadr[m.joint("cubeA_joint").id])
        self.qpos_b = int(m.jnt_qposadr[m.joint("cubeB_joint").id])
        self.dof_a = int(m.jnt_dofadr[m.joint("cubeA_joint").id])

    # -- model ---------------------------------------------------------------------------
    def _build_mj_model(self) -> mujoco.MjModel:
        c: StackCubeConfig = self._config
        spec = self._new_spec()
        scene.add_table_scene(spec)
        h = c.cube_half_size
        for name, rgba, y in (("cubeA", RED, -0.05), ("cubeB", GREEN, 0.05)):
            body = spec.worldbody.add_body(name=name, pos=(0.0, y, h))
            body.add_freejoint(name=f"{name}_joint")
            body.add_geom(
                name=name,
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=(h, h, h),
                rgba=rgba,
                density=DENSITY,
                friction=(c.cube_friction, 0.005, 0.0001),
                group=2,
            )
        scene.add_camera(spec, "render_camera", (0.6, 0.7, 0.6), (0.0, 0.0, 0.35), 1.0)
        scene.add_camera(spec, "base_camera", (0.3, 0.0, 0.6), (-0.1, 0.0, 0.1), math.pi / 2)
        pad_cube = pair_friction(robot.FINGER_FRICTION, c.cube_friction)
        cube_table = pair_friction(c.cube_friction, scene.DEFAULT_FRICTION)
        pairs = [("cubeA", "cubeB", c.cube_friction)]
        for cube in ("cubeA", "cubeB"):
            pairs += [(g, cube, pad_cube) for g in (*self.pad_names, "hand_capsule")]
            pairs.append((cube, "table_top", cube_table))
        pad_table = pair_friction(robot.FINGER_FRICTION, scene.DEFAULT_FRICTION)
        pairs += [(p, "table_top", pad_table) for p in self.pad_names]
        self._set_contacts(spec, pairs)
        return spec.compile()

    # -- reset / terms -----------------------------------------------------------------------
    def _sample(self, rng: jax.Array) -> mjx.Data:
        c: StackCubeConfig = self._config
        k_robot, k_off, k_a, k_b, k_yaw = jax.random.split(rng, 5)
        robot_q = robot.rest_qpos(k_robot, c.robot_init_qpos_noise, j7=-math.pi / 4)
        half = jnp.asarray(c.region_half)
        offset = jax.random.uniform(k_off, (2,), minval=-c.offset_range, maxval=c.offset_range)
        a_xy = jax.random.uniform(k_a, (2,), minval=-half, maxval=half)
        cands = jax.random.uniform(k_b, (100, 2), minval=-half, maxval=half)
        min_dist = 2 * (math.sqrt(2) * c.cube_half_size + 0.001)
        ok = jnp.linalg.norm(cands - a_xy, axis=1) > min_dist
        b_xy = jnp.where(jnp.any(ok), cands[jnp.argmax(ok)], jnp.zeros(2))
        yaws = jax.random.uniform(k_yaw, (2,), minval=0.0, maxval=2 * math.pi)
        qpos = jnp.asarray(self._mj_model.qpos0, jnp.float32)
        qpos = qpos.at[jnp.asarray(self._robot_qpos)].set(robot_q)
        for adr, xy, yaw in ((self.qpos_a, a_xy, yaws[0]), (self.qpos_b, b_xy, yaws[1])):
            pose = jnp.concatenate([xy + offset, jnp.array([c.cube_half_size]), yaw_quat(yaw)])
            qpos = qpos.at[adr : adr + 7].set(pose)
        return self._initial_data(qpos)

    def cube_poses(self, data: mjx.Data) -> tuple[jax.Array, jax.Array]:
        """Poses [x, y, z, qw, qx, qy, qz] of cubeA and cubeB."""
        pa = jnp.concatenate([data.xpos[self.body_a], data.xquat[self.body_a]])
        pb = jnp.concatenate([data.xpos[self.body_b], data.xquat[self.body_b]])
        return pa, pb

    def terms(self, data: mjx.Data) -> dict[str, jax.Array]:
        """ManiSkill's StackCube reward cases, success and the grasp flag for ``data``."""
        c: StackCubeConfig = self._config
        h = c.cube_half_size
        pa, pb = data.xpos[self.body_a], data.xpos[self.body_b]
        tcp = self.tcp_pos(data)
        vel = data.qvel[self.dof_a : self.dof_a + 6]
        lin, ang = jnp.linalg.norm(vel[:3]), jnp.linalg.norm(vel[3:])
        grasped = self.is_grasping(data, self.geom_a)
        off = pa - pb
        on_b = (jnp.linalg.norm(off[:2]) <= math.sqrt(2) * h + 0.005) & (
            jnp.abs(off[2] - 2 * h) <= 0.005
        )
        static = (lin <= 0.01) & (ang <= 0.5)
        success = on_b & static & ~grasped
        target = pb + jnp.array([0.0, 0.0, 2 * h])
        reach = 2.0 * (1.0 - jnp.tanh(5.0 * jnp.linalg.norm(tcp - pa)))
        place = 1.0 - jnp.tanh(5.0 * jnp.linalg.norm(pa - target))
        fingers = self.robot_qpos(data)[7:]
        ungrasp = jnp.where(grasped, jnp.sum(fingers) / (2 * robot.GRIPPER_HIGH), 1.0)
        static_r = 1.0 - jnp.tanh(10.0 * lin + ang)
        dense = jnp.where(grasped, 4.0 + place, reach)
        dense = jnp.where(on_b, 6.0 + 0.5 * (ungrasp + static_r), dense)
        dense = jnp.where(success, 8.0, dense)
        return {
            "reach": reach,
            "place": place * grasped,
            "ungrasp": ungrasp * on_b,
            "static": static_r * on_b,
            "dense": dense,
            "success": success,
            "fail": jnp.asarray(False),
            "grasped": grasped,
            "on_b": on_b,
            "is_static": static,
            "tcp_dist": jnp.linalg.norm(tcp - pa),
            "target_dist": jnp.linalg.norm(pa - target),
        }

    def _extra_obs(self, data: mjx.Data) -> jax.Array:
        tcp = self.tcp_pos(data)
        pa, pb = self.cube_poses(data)
        return jnp.concatenate([pa, pb, pa[:3] - tcp, pb[:3] - tcp, pb[:3] - pa[:3]])

    def progress(self, state) -> jax.Array:
        """Stage (reach / carry / settle / done) plus a distance fraction, in [0, 1]."""
        t = self.terms(state.pipeline_state)
        reach = 0.25 * jnp.clip(1.0 - t["tcp_dist"] / REACH_SCALE, 0.0, 1.0)
        carry = 0.25 + 0.5 * jnp.clip(1.0 - t["target_dist"] / CARRY_SCALE, 0.0, 1.0)
        p = jnp.where(t["grasped"], carry, reach)
        p = jnp.where(t["on_b"], 0.75 + 0.25 * t["is_static"] * ~t["grasped"], p)
        p = jnp.where(t["success"], 1.0, p)
        return p.astype(jnp.float32)

    # -- oracle -----------------------------------------------------------------------------
    def make_oracle(self) -> Oracle:
        """The scripted solver (``rzjax.tasks.stack_cube_oracle``)."""
        return stack_cube_oracle.oracle(self)
