"""PushCube-v1 in MJX: push the blue cube into the red/white target region (50 steps).

Scene (ManiSkill's ``push_cube.py``): the table scene, the Panda at (-0.615, 0, 0) in its
rest pose (joint 7 = +pi/4, arm noise N(0, 0.02)), a 4 cm blue cube (half-size 0.02, density
1000 -> 0.064 kg) with xy ~ U([-0.1, 0.1]^2), z = 0.02, no yaw, and a visual-only target of
five coaxial discs (radii r, 4r/5, ... r/5, r = 0.1, red/white) at the cube's xy + (0.2, 0) and
z = 0.001 (a mocap body, so ``AutoResetWrapper`` restores it).

Success: |cube_xy - goal_xy| < 0.1 and cube_z < 0.025. No fail condition; success ends the
episode only with ``terminate_on_success`` (see ``TaskConfig``). Dense reward (the current
version, maximum 4; ``reward`` = dense / 4):
``(1 - tanh(5 d_reach)) + place * reached + place * z_term * reached`` with the push point
cube + (-0.025, 0, 0), reached = d_reach < 0.01, place = 1 - tanh(5 |cube_xy - goal_xy|),
z_term = 1 - tanh(5 |cube_z - 0.02|); 4 on success.

Observation (35): qpos 9, qvel 9, tcp_pose 7, goal_pos 3, obj_pose 7 (poses xyz + wxyz).

``progress`` = clip(1 - |cube_xy - goal_xy| / 0.2, 0, 1): 0 at reset (the goal is always
0.2 m away), 0.5 at the success boundary, 1 with the cube at the target's centre.

Physics (MJX deviations): sim_dt 0.01 s as ManiSkill (5 substeps per 0.05 s control step),
implicitfast, 4 Newton iterations, 4 line-search iterations (more line-search iterations cost
time without changing the pushes), elliptic cones (with pyramidal cones 4 iterations let the
light cube's box-box contacts blow up in some pushes; elliptic cones also need 3 instead of 4
rows per contact). Explicit contact pairs only (pads-cube, hand-cube, cube-table, pads-table)
with PhysX's averaged friction (pads-cube 1.15, cube-table 0.3); the arm links never collide;
the table collides as the plane z = 0. A cheaper setting is ``sim_dt=1/60,
solver_iterations=6`` (3 substeps): the larger step needs the 6 iterations, at 4 it launches the
cube off the pads in some pushes (docs/benchmarks.md, "Physics (GPU)" and "Physics (CPU)").
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx

from rzjax import validate
from rzjax.tasks import push_cube_oracle, scene
from rzjax.tasks.base import Oracle
from rzjax.tasks.panda import robot
from rzjax.tasks.panda.task import PandaCubeConfig, PandaTask
from rzjax.tasks.scene import pair_friction

CUBE_RGBA = (12 / 255, 42 / 255, 160 / 255, 1.0)
RED = (194 / 255, 19 / 255, 22 / 255, 1.0)
WHITE = (1.0, 1.0, 1.0, 1.0)
DENSITY = 1000.0

__all__ = ["PushCube", "PushCubeConfig"]


@dataclasses.dataclass(frozen=True)
class PushCubeConfig(PandaCubeConfig):
    """PushCube-v1 constants (ManiSkill's ``push_cube.py``); MJX solver: ``PandaCubeConfig``'s
    defaults (4 Newton and 4 line-search iterations, elliptic cones)."""

    episode_length: int = 50
    robot_init_qpos_noise: float = 0.02
    cube_half_size: float = 0.02
    cube_xy_range: float = 0.1  # xy ~ U([-range, range]^2)
    goal_radius: float = 0.1
    cube_friction: float = scene.DEFAULT_FRICTION

    RULES = {
        "robot_init_qpos_noise": validate.at_least(0),
        "cube_half_size": validate.above(0),
        "cube_xy_range": validate.at_least(0),
        "goal_radius": validate.above(0),
        "cube_friction": validate.above(0),
    }


class PushCube(PandaTask):
    """PushCube-v1: push the cube to the target (dense reward max 4, 50 steps)."""

    name = "push_cube"
    goal = "The cube is at the target position"
    camera = "render_camera"
    config_class = PushCubeConfig
    reward_terms = ("reach", "place", "z_align")
    max_dense = 4.0

    def __init__(self, config: PushCubeConfig = PushCubeConfig()):
        super().__init__(config)
        m = self._mj_model
        self.cube_body = m.body("cube").id
        self.cube_qpos = int(m.jnt_qposadr[m.joint("cube_joint").id])
        self.goal_mocap = int(m.body_mocapid[m.body("goal").id])

    # -- model ---------------------------------------------------------------------------
    def _build_mj_model(self) -> mujoco.MjModel:
        c: PushCubeConfig = self._config
        spec = self._new_spec()
        scene.add_table_scene(spec)
        h = c.cube_half_size
        cube = spec.worldbody.add_body(name="cube", pos=(0.0, 0.0, h))
        cube.add_freejoint(name="cube_joint")
        cube.add_geom(
            name="cube",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=(h, h, h),
            rgba=CUBE_RGBA,
            density=DENSITY,
            friction=(c.cube_friction, 0.005, 0.0001),
            group=2,
        )
        goal = spec.worldbody.add_body(name="goal", pos=(0.2, 0.0, 0.001), mocap=True)
        r = c.goal_radius
        for k in range(5):  # coaxial discs, each a hair above the larger one (no z-fighting)
            goal.add_geom(
                name=f"goal_disc{k}",
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=(r * (5 - k) / 5, 0.0005, 0.0),
                pos=(0.0, 0.0, 0.0002 * k),
                rgba=RED if k % 2 == 0 else WHITE,
                group=1,
                **scene.VISUAL_BITS,
            )
        scene.add_camera(spec, "render_camera", (0.6, 0.7, 0.6), (0.0, 0.0, 0.35), 1.0)
        scene.add_camera(spec, "base_camera", (0.3, 0.0, 0.6), (-0.1, 0.0, 0.1), math.pi / 2)
        pad_cube = pair_friction(robot.FINGER_FRICTION, c.cube_friction)
        left, right = self.pad_names
        self._set_contacts(
            spec,
            [
                (left, "cube", pad_cube),
                (right, "cube", pad_cube),
                ("hand_capsule", "cube", pad_cube),
                ("cube", "table_top", pair_friction(c.cube_friction, scene.DEFAULT_FRICTION)),
                (left, "table_top", pair_friction(robot.FINGER_FRICTION, 0.3)),
                (right, "table_top", pair_friction(robot.FINGER_FRICTION, 0.3)),
            ],
        )
        return spec.compile()

    # -- reset / terms -----------------------------------------------------------------------
    def _sample(self, rng: jax.Array) -> mjx.Data:
        c: PushCubeConfig = self._config
        k_robot, k_cube = jax.random.split(rng)
        robot_q = robot.rest_qpos(k_robot, c.robot_init_qpos_noise, j7=math.pi / 4)
        xy = jax.random.uniform(k_cube, (2,), minval=-c.cube_xy_range, maxval=c.cube_xy_range)
        qpos = jnp.asarray(self._mj_model.qpos0, jnp.float32)
        qpos = qpos.at[jnp.asarray(self._robot_qpos)].set(robot_q)
        cube = jnp.concatenate([xy, jnp.array([c.cube_half_size, 1.0, 0.0, 0.0, 0.0])])
        qpos = qpos.at[self.cube_qpos : self.cube_qpos + 7].set(cube)
        goal = jnp.concatenate([xy + jnp.array([0.1 + c.goal_radius, 0.0]), jnp.array([0.001])])
        return self._initial_data(qpos, mocap_pos={self.goal_mocap: goal})

    def cube_pose(self, data: mjx.Data) -> jax.Array:
        """Cube [x, y, z, qw, qx, qy, qz] (same substep as the TCP, see ``panda.task``)."""
        return jnp.concatenate([data.xpos[self.cube_body], data.xquat[self.cube_body]])

    def goal_pos(self, data: mjx.Data) -> jax.Array:
        """Target region centre (z = 0.001)."""
        return data.mocap_pos[self.goal_mocap]

    def terms(self, data: mjx.Data) -> dict[str, jax.Array]:
        """ManiSkill's PushCube reward terms, dense reward and success for ``data``."""
        c: PushCubeConfig = self._config
        cube = data.xpos[self.cube_body]
        goal = self.goal_pos(data)
        push_point = cube + jnp.array([-c.cube_half_size - 0.005, 0.0, 0.0])
        d_reach = jnp.linalg.norm(push_point - self.tcp_pos(data))
        reach = 1.0 - jnp.tanh(5.0 * d_reach)
        reached = (d_reach < 0.01).astype(jnp.float32)
        d_goal = jnp.linalg.norm(cube[:2] - goal[:2])
        place = 1.0 - jnp.tanh(5.0 * d_goal)
        z_term = 1.0 - jnp.tanh(5.0 * jnp.abs(cube[2] - c.cube_half_size))
        success = (d_goal < c.goal_radius) & (cube[2] < c.cube_half_size + 0.005)
        dense = reach + place * reached + place * z_term * reached
        return {
            "reach": reach,
            "place": place * reached,
            "z_align": place * z_term * reached,
            "dense": jnp.where(success, 4.0, dense),
            "success": success,
            "fail": jnp.asarray(False),
            "goal_dist": d_goal,
        }

    def _extra_obs(self, data: mjx.Data) -> jax.Array:
        return jnp.concatenate([self.goal_pos(data), self.cube_pose(data)])

    def progress(self, state) -> jax.Array:
        """1 - remaining cube-to-target distance / initial distance (0.2 m), in [0, 1]."""
        c: PushCubeConfig = self._config
        d = self.terms(state.pipeline_state)["goal_dist"]
        return jnp.clip(1.0 - d / (0.1 + c.goal_radius), 0.0, 1.0).astype(jnp.float32)

    # -- oracle -----------------------------------------------------------------------------
    def make_oracle(self) -> Oracle:
        """The scripted solver (``rzjax.tasks.push_cube_oracle``)."""
        return push_cube_oracle.oracle(self)
