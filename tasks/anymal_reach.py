"""AnymalC-Reach-v1 in MJX: walk ANYmal C's base to within 0.35 m of a goal on flat ground.

ManiSkill's ``quadruped_reach.py`` / ``anymal_c.py``:

* Scene: flat checker ground at z = 0, ManiSkill's lights (ambient 0.3, directional lights
  along (1, 1, -1) and (0, 0, -1); their diffuse intensity is halved to 0.5 because MuJoCo-style
  shading without tone mapping saturates the light-grey floor to white), a visual-only green
  goal sphere (r 0.2 m, on a mocap body) at goal_x ~ U(2, 3), goal_y ~ U(-1, 1), z = 0.
* Robot: ANYmal C (``rzjax.tasks.anymal``) in the "standing" keyframe at base height 0.545 m,
  identity orientation, zero velocity, no noise.
* Action: 12-D in [-1, 1], ``pd_joint_delta_pos``: target = *measured* qpos + 0.225 a (rad),
  joints in ManiSkill's order (``anymal.JOINTS``: 4 HAA, 4 HFE, 4 KFE); position actuators
  kp 80, kv 2, +-100 N m. Non-finite actions are zeroed and flagged (``metrics['bad_action']``).
* Episode: 200 control steps at 20 Hz; done on fail (ManiSkill also terminates on success;
  here only with ``terminate_on_success``: see ``TaskConfig`` for why).
* success = d < 0.35 m and not fallen, d = |goal_xy - base_xy|. fail = fallen.
* Dense reward r = 1 + 2 (1 - tanh d) - 2 v_z^2 - 0.05 (w_x^2 + w_y^2) - [knee contact]
  - 0.05 |q - q_standing|, 0 when fallen (root velocities in the world frame);
  ``reward_mode`` "normalized_dense" (default, r / 3), "dense" or "sparse" (success - fail).
  ``metrics['reward/<term>']`` are the weighted summands: reach (2 (1 - tanh d)), lin_vel_z,
  ang_vel_xy, knee_contact, qpos.
* Observation (35): qpos 12, qvel 12 (ManiSkill joint order), root linear velocity 3, root
  angular velocity 3 (world frame), reached_goal 1 (= success), goal_xy 2, goal_xy - base_xy 2.
* Cameras: ``render_camera`` = ManiSkill's human render camera, fixed in the world, look_at
  (-2, 1.5, 3) -> (1.5, 0, 0.5), fovy 1 rad (57.3 deg); it sees the start pose and the whole
  goal region. ``base_camera`` = the sensor camera on the base, look_at (0.5, 0, 0.1) ->
  (1, 0, 0), fovy 90 deg.

``progress`` = 1 - d / d_0 clipped to [0, 1] (d_0 = the episode's initial distance).

Deviations from ManiSkill (documented for the README):

* **Contacts.** Only the foot spheres collide (with the ground; friction 1.15 = PhysX's average
  of 2.0 and 0.3). ManiSkill's "net contact force > 1 N" tests are replaced by geometry: the
  base is *fallen* when the lowest point of any base-link collision primitive (box and four
  capsules) is below ``contact_height`` (5 mm), and a *knee contact* is the same test on the
  four knee-drive capsules (``*_KFE`` links). Neither collides physically, so a fallen robot
  sinks into the ground; the episode has ended by then.
* **Physics step** 0.0125 s (4 substeps per 0.05 s control step; PhysX used 0.01 s),
  implicitfast, 4 Newton iterations, 3 line-search iterations. The fewest that stay stable:
  at 0.025 s or with 2 Newton iterations the light-gravity stance bounces and the gait fails,
  while a smaller step or more line-search iterations only add cost.
* Gravity follows ManiSkill (only the base link's 6.222 kg is pulled down, ``anymal``).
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
from rzjax.tasks import anymal, anymal_reach_oracle, scene
from rzjax.tasks.base import MjxTask, Oracle, TaskConfig, episode_done, nan_guard

__all__ = [
    "REWARD_TERMS",
    "AnymalReach",
    "AnymalReachConfig",
    "camera_sees",
    "lowest_point",
    "sample_goal",
]

REWARD_TERMS = ("reach", "lin_vel_z", "ang_vel_xy", "knee_contact", "qpos")
REWARD_MODES = ("normalized_dense", "dense", "sparse")
GOAL_RGBA = (0.12, 0.75, 0.2, 1.0)
DENSE_MAX = 3.0
LIGHT_SCALE = 0.5


@dataclasses.dataclass(frozen=True)
class AnymalReachConfig(TaskConfig):
    """AnymalC-Reach-v1 constants (ManiSkill's ``quadruped_reach.py``)."""

    episode_length: int = 200
    sim_dt: float = 0.0125  # 4 substeps per control step (PhysX: 0.01 s)
    solver_iterations: int = 4
    ls_iterations: int = 3
    action_scale: float = 0.225  # rad per unit action (13.5 / 60, Omni Isaac Gym's scale)
    goal_x_range: tuple[float, float] = (2.0, 3.0)
    goal_y_range: tuple[float, float] = (-1.0, 1.0)
    goal_radius: float = 0.2  # visual only
    success_distance: float = 0.35
    contact_height: float = 0.005  # lowest-point height that counts as touching the ground
    reward_mode: str = "normalized_dense"

    RULES = {
        "solver_iterations": validate.at_least(1),
        "ls_iterations": validate.at_least(1),
        "action_scale": validate.above(0),
        "goal_x_range": validate.ORDERED,
        "goal_y_range": validate.ORDERED,
        "goal_radius": validate.above(0),
        "success_distance": validate.above(0),
        "contact_height": validate.at_least(0),
        "reward_mode": validate.one_of(REWARD_MODES),
    }


def sample_goal(rng: jax.Array, config: AnymalReachConfig) -> jax.Array:
    """Goal xy ~ U(goal_x_range) x U(goal_y_range) (ManiSkill: x 2.5 +- 0.5, y +- 1)."""
    kx, ky = jax.random.split(rng)
    gx = jax.random.uniform(kx, (), minval=config.goal_x_range[0], maxval=config.goal_x_range[1])
    gy = jax.random.uniform(ky, (), minval=config.goal_y_range[0], maxval=config.goal_y_range[1])
    return jnp.stack([gx, gy])


def lowest_point(data: mjx.Data, geom_ids: jax.Array, types: np.ndarray, sizes: jax.Array):
    """World z of the lowest point of each box / cylinder / capsule / sphere geom (pure)."""
    z = data.geom_xpos[geom_ids, 2]
    rz = data.geom_xmat[geom_ids, 2, :]  # row 2: the z-components of the geom's local axes
    box = z - jnp.sum(sizes * jnp.abs(rz), axis=-1)
    uz = jnp.abs(rz[:, 2])
    disc = sizes[:, 0] * jnp.sqrt(jnp.clip(1.0 - uz * uz, 0.0, 1.0))
    cyl = z - sizes[:, 1] * uz - disc
    cap = z - sizes[:, 1] * uz - sizes[:, 0]
    sph = z - sizes[:, 0]
    t = jnp.asarray(types)
    return jnp.where(
        t == int(mujoco.mjtGeom.mjGEOM_BOX),
        box,
        jnp.where(
            t == int(mujoco.mjtGeom.mjGEOM_CYLINDER),
            cyl,
            jnp.where(t == int(mujoco.mjtGeom.mjGEOM_CAPSULE), cap, sph),
        ),
    )


class AnymalReach(MjxTask):
    """AnymalC-Reach-v1: walk the base to the green goal within 200 steps (10 s)."""

    name = "anymal_reach"
    goal = "The quadruped robot is at the target position"
    camera = "render_camera"
    config_class = AnymalReachConfig

    def __init__(self, config: AnymalReachConfig = AnymalReachConfig()):
        super().__init__(config)
        m = self._mj_model
        self.joint_qpos = np.array([m.jnt_qposadr[m.joint(j).id] for j in anymal.JOINTS])
        self.joint_dof = np.array([m.jnt_dofadr[m.joint(j).id] for j in anymal.JOINTS])
        self.goal_mocap = int(m.body_mocapid[m.body("goal").id])
        self.standing_qpos = jnp.asarray(m.key("standing").qpos, jnp.float32)
        self.standing_joints = jnp.asarray(anymal.STANDING_QPOS, jnp.float32)
        base = [m.geom(n).id for n in anymal.BASE_GEOMS]
        knee = [m.geom(n).id for n in anymal.KNEE_GEOMS]
        self._probe = {
            k: (np.array(ids), m.geom_type[ids].copy(), jnp.asarray(m.geom_size[ids], jnp.float32))
            for k, ids in (("base", base), ("knee", knee))
        }

    # -- model -----------------------------------------------------------------------------
    def _build_mj_model(self) -> mujoco.MjModel:
        c: AnymalReachConfig = self._config
        spec = mujoco.MjSpec.from_string(anymal.anymal_xml())
        scene.set_solver(
            spec, sim_dt=c.sim_dt, iterations=c.solver_iterations, ls_iterations=c.ls_iterations
        )
        scene.add_table_scene(spec, table=False)
        for light in spec.lights:  # two unit suns + 0.3 ambient saturate the light floor
            light.diffuse = tuple(LIGHT_SCALE * np.asarray(light.diffuse))
        ground = spec.geom("ground")
        ground.contype, ground.conaffinity = 0, 1  # feet are contype 1 / conaffinity 0
        ground.friction = (0.3, 0.005, 0.0001)
        goal = spec.worldbody.add_body(name="goal", pos=(2.5, 0.0, 0.0), mocap=True)
        goal.add_geom(
            name="goal", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=(c.goal_radius, 0, 0),
            rgba=GOAL_RGBA, contype=0, conaffinity=0, group=2,
        )  # fmt: skip
        scene.add_camera(spec, "render_camera", (-2.0, 1.5, 3.0), (1.5, 0.0, 0.5), 1.0)
        self._add_base_camera(spec)
        return spec.compile()

    @staticmethod
    def _add_base_camera(spec: mujoco.MjSpec) -> None:
        eye, target = np.array([0.5, 0.0, 0.1]), np.array([1.0, 0.0, 0.0])
        xy = np.asarray(scene.look_at_xyaxes(eye, target)).reshape(2, 3)
        mat = np.stack([xy[0], xy[1], np.cross(xy[0], xy[1])], axis=1)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, mat.reshape(-1))
        spec.body("base").add_camera(name="base_camera", pos=eye, quat=quat, fovy=90.0)

    # -- Env API -----------------------------------------------------------------------------
    @property
    def action_size(self) -> int:
        """pd_joint_delta_pos over the 12 leg joints."""
        return len(anymal.JOINTS)

    def reset(self, rng: jax.Array) -> State:
        """Standing keyframe (no noise) and a goal drawn from ManiSkill's ranges."""
        rng = jnp.asarray(rng)
        if rng.shape != (2,):
            raise ValueError(f"reset expects one PRNG key of shape (2,), got {rng.shape}")
        data = self.initial_data(sample_goal(rng, self._config))
        t = self.terms(data)
        info = {"initial_distance": t["distance"]}
        metrics = {"nan": jnp.float32(0.0)}
        return self._state(data, t, metrics, info, jnp.float32(0.0))

    def step(self, state: State, action: jax.Array) -> State:
        """One 0.05 s pd_joint_delta_pos step (target = measured qpos + 0.225 a)."""
        action = jnp.asarray(action)
        if action.shape != (self.action_size,):
            raise ValueError(
                f"action must have shape ({self.action_size},), got {tuple(action.shape)}"
            )
        bad = ~jnp.all(jnp.isfinite(action))
        action = jnp.clip(jnp.where(jnp.isfinite(action), action, 0.0), -1.0, 1.0)
        data = state.pipeline_state
        ctrl = data.qpos[self.joint_qpos] + self._config.action_scale * action
        data = self.physics_step(data, ctrl)
        t = self.terms(data)
        return self._state(data, t, state.metrics, state.info, bad.astype(jnp.float32))

    def progress(self, state: State) -> jax.Array:
        """1 - distance / initial distance, clipped to [0, 1]."""
        data = state.pipeline_state
        d = self.terms(data)["distance"]
        # Episodes start at base xy = 0, so |goal| is d_0 even where a wrapper dropped the info.
        d0 = state.info.get("initial_distance", jnp.linalg.norm(self.goal_xy(data)))
        return jnp.clip(1.0 - d / jnp.maximum(d0, 1e-6), 0.0, 1.0).astype(jnp.float32)

    # -- task quantities ---------------------------------------------------------------------
    def initial_data(self, goal_xy: jax.Array, qpos: jax.Array | None = None) -> mjx.Data:
        """Data at the standing keyframe (or ``qpos``) with the goal at ``goal_xy`` (forwarded)."""
        goal = jnp.concatenate([jnp.asarray(goal_xy, jnp.float32), jnp.zeros(1)])
        data = self.make_data()
        data = data.replace(
            qpos=self.standing_qpos if qpos is None else jnp.asarray(qpos, jnp.float32),
            ctrl=self.standing_joints,
            mocap_pos=data.mocap_pos.at[self.goal_mocap].set(goal),
        )
        return mjx.forward(self._mjx_model, data)

    def goal_xy(self, data: mjx.Data) -> jax.Array:
        """The goal's xy position."""
        return data.mocap_pos[self.goal_mocap, :2]

    def root_velocities(self, data: mjx.Data) -> tuple[jax.Array, jax.Array]:
        """Root linear and angular velocity in the world frame (MuJoCo's free-joint angular
        velocity is in the body frame)."""
        quat = data.qpos[3:7] / jnp.linalg.norm(data.qpos[3:7])
        return data.qvel[0:3], bm.rotate(data.qvel[3:6], quat)

    def lowest_points(self, data: mjx.Data, which: str) -> jax.Array:
        """World z of the lowest point of each ``which`` ("base" or "knee") primitive."""
        if which not in self._probe:
            raise ValueError(f"which must be one of {sorted(self._probe)}, got {which!r}")
        ids, types, sizes = self._probe[which]
        return lowest_point(data, ids, types, sizes)

    def touching(self, data: mjx.Data, which: str) -> jax.Array:
        """Per-geom flags: the ``which`` ("base" or "knee") primitives are at the ground."""
        return self.lowest_points(data, which) < self._config.contact_height

    def terms(self, data: mjx.Data) -> dict[str, jax.Array]:
        """Distance, success, fail, weighted reward terms and the dense reward of ``data``."""
        c: AnymalReachConfig = self._config
        to_goal = self.goal_xy(data) - data.qpos[:2]
        d = jnp.linalg.norm(to_goal)
        fallen = jnp.any(self.touching(data, "base"))
        knee = jnp.any(self.touching(data, "knee")).astype(jnp.float32)
        lin, ang = self.root_velocities(data)
        q = data.qpos[self.joint_qpos]
        terms = {
            "reach": 2.0 * (1.0 - jnp.tanh(d)),
            "lin_vel_z": -2.0 * lin[2] ** 2,
            "ang_vel_xy": -0.05 * (ang[0] ** 2 + ang[1] ** 2),
            "knee_contact": -1.0 * knee,
            "qpos": -0.05 * jnp.linalg.norm(q - self.standing_joints),
        }
        dense = jnp.where(fallen, 0.0, 1.0 + sum(terms.values()))
        success = (d < c.success_distance) & ~fallen
        return {**terms, "distance": d, "to_goal": to_goal, "success": success, "fail": fallen,
                "dense": dense, "lin_vel": lin, "ang_vel": ang}  # fmt: skip

    def observe(self, data: mjx.Data, terms: dict[str, jax.Array]) -> jax.Array:
        """The 35-D state observation (layout in the module docstring)."""
        return jnp.concatenate([
            data.qpos[self.joint_qpos],
            data.qvel[self.joint_dof],
            terms["lin_vel"],
            terms["ang_vel"],
            terms["success"].astype(jnp.float32)[None],
            self.goal_xy(data),
            terms["to_goal"],
        ]).astype(jnp.float32)  # fmt: skip

    def _reward(self, terms: dict[str, jax.Array]) -> jax.Array:
        mode = self._config.reward_mode
        if mode == "sparse":
            return terms["success"].astype(jnp.float32) - terms["fail"].astype(jnp.float32)
        return terms["dense"] / (DENSE_MAX if mode == "normalized_dense" else 1.0)

    def _state(self, data, t, metrics, info, bad_action) -> State:
        success = t["success"].astype(jnp.float32)
        fail = t["fail"].astype(jnp.float32)
        metrics = dict(metrics)
        metrics.update({f"reward/{k}": jnp.asarray(t[k], jnp.float32) for k in REWARD_TERMS})
        metrics.update(
            success=success,
            fail=fail,
            distance=t["distance"],
            dense=jnp.asarray(t["dense"], jnp.float32),
            bad_action=bad_action,
        )
        metrics.setdefault("nan", jnp.float32(0.0))
        reward = jnp.asarray(self._reward(t), jnp.float32)
        done = episode_done(self._config, success, fail)
        state = State(data, self.observe(data, t), reward, done, metrics, dict(info))
        return nan_guard(state)

    def make_oracle(self) -> Oracle:
        """The scripted walking gait (``rzjax.tasks.anymal_reach_oracle``)."""
        return anymal_reach_oracle.oracle(self)


def camera_sees(task: AnymalReach, points: np.ndarray, camera: str = "render_camera") -> np.ndarray:
    """Host helper: whether world ``points`` project inside ``camera``'s square image."""
    m = task.mj_model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    cam = m.camera(camera).id
    pos, mat = d.cam_xpos[cam], d.cam_xmat[cam].reshape(3, 3)
    local = (np.asarray(points) - pos) @ mat  # camera frame: x right, y up, -z forward
    tan = math.tan(math.radians(m.cam_fovy[cam]) / 2)
    depth = -local[:, 2]
    return (depth > 0) & (np.abs(local[:, 0]) < tan * depth) & (np.abs(local[:, 1]) < tan * depth)
