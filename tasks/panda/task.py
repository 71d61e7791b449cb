"""The one base of the four Panda tasks (push_cube, stack_cube, peg_insertion, open_drawer).

A subclass builds its model on ``_new_spec`` / ``_set_contacts``, samples an initial
``mjx.Data`` (``_sample``, finished by ``_initial_data``) and computes its task terms
(``terms``) and observation block (``_extra_obs``); this class turns them into Brax states:

* observation: ManiSkill's flat state, qpos 9, qvel 9, tcp_pose 7, then the task's block;
* ``reward = dense / max_dense`` (ManiSkill's default ``normalized_dense``), at reset too (as
  anymal_reach); ``done`` on fail, and on success only with ``terminate_on_success``
  (``tasks.base.episode_done``);
* metrics: every reward term as ``reward/<term>``, ``success``, ``fail``, ``dense``,
  ``bad_action`` (a non-finite action was zeroed) and ``nan`` (``tasks.base.nan_guard``);
  ``info`` holds nothing of the task's own (Brax's wrappers add theirs).

Control is ManiSkill's ``pd_joint_delta_pos`` (``robot.joint_delta_ctrl``) for one 0.05 s step.
``is_grasping`` is ManiSkill's grasp test on the model's contact pads.

Kinematic quantities (TCP, object poses) are read from ``data.xpos``/``site_xpos`` after the
last substep, i.e. they lag ``qpos`` by one physics substep (MuJoCo's ``mj_step`` semantics);
all of them lag together, so relative positions stay consistent and no extra kinematics pass
is paid per control step. ``reset`` runs a full ``mjx.forward`` so its state is exact.

Everything a reset samples that later steps need lives in ``pipeline_state`` (qpos, mocap
poses), never in ``info``, so Brax's ``AutoResetWrapper`` restores it correctly.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
from brax.envs.base import State
from mujoco import mjx

from rzjax import validate
from rzjax.tasks import scene
from rzjax.tasks.base import MjxTask, TaskConfig, episode_done, nan_guard
from rzjax.tasks.panda import grasp, mjcf, robot

__all__ = ["PandaConfig", "PandaCubeConfig", "PandaTask"]


@dataclasses.dataclass(frozen=True)
class PandaConfig(TaskConfig):
    """Settings of every Panda task: MJX's Newton iterations (``solver()`` hands the MJX solver
    settings to the model)."""

    solver_iterations: int = 4

    RULES = {"solver_iterations": validate.at_least(1)}

    def solver(self) -> dict[str, Any]:
        """The ``scene.set_solver`` keywords of this config (the rest keep that one's defaults)."""
        return {"sim_dt": self.sim_dt, "iterations": self.solver_iterations}


@dataclasses.dataclass(frozen=True)
class PandaCubeConfig(PandaConfig):
    """The cube tasks' settings (push_cube, stack_cube): a 0.01 s physics step, and MJX's
    line-search iterations and friction cone besides its Newton iterations."""

    sim_dt: float = 0.01
    ls_iterations: int = 4
    cone: str = "elliptic"

    RULES = {"ls_iterations": validate.at_least(1), "cone": validate.one_of(scene.CONES)}

    def solver(self) -> dict[str, Any]:
        """The ``scene.set_solver`` keywords of this config."""
        return {**super().solver(), "ls_iterations": self.ls_iterations, "cone": self.cone}


class PandaTask(MjxTask):
    """Base of the Panda tasks; subclasses implement ``_build_mj_model``, ``_sample``,
    ``terms``, ``_extra_obs`` and ``progress`` and set ``reward_terms`` and ``max_dense``
    (and ``stiff_grip`` for a model with capsule pads and stiff contacts)."""

    config_class: type[PandaConfig] = PandaConfig
    reward_terms: tuple[str, ...] = ()
    max_dense: float = 1.0
    stiff_grip: bool = False
    # Tasks that call ``is_grasping``: with impl="warp" their pad pairs get contact sensors.
    grasp_test: bool = False

    def __init__(self, config):
        super().__init__(config)
        m = self._mj_model
        self.idx = robot.PandaIndices.from_model(m)
        self._robot_qpos = tuple(self.idx.qpos)
        self._robot_dof = tuple(self.idx.dof)
        self.pads = tuple(m.geom(n).id for n in self.pad_names)
        self._pad_sensors = grasp.pad_sensors(m) if config.impl == "warp" else None

    @property
    def action_size(self) -> int:
        """pd_joint_delta_pos: 7 arm joint deltas + 1 absolute gripper target."""
        return robot.ACTION_SIZE

    # -- subclass hooks ---------------------------------------------------------------------
    def _sample(self, rng: jax.Array) -> mjx.Data:
        """Initial data of one episode (build it with ``_initial_data``)."""
        raise NotImplementedError

    def terms(self, data: mjx.Data) -> dict[str, jax.Array]:
        """Reward terms plus ``dense``, ``success`` and ``fail`` (bools) for ``data``."""
        raise NotImplementedError

    def _extra_obs(self, data: mjx.Data) -> jax.Array:
        """The task's observation block (after qpos, qvel and tcp_pose)."""
        raise NotImplementedError

    # -- model building ---------------------------------------------------------------------
    def _new_spec(self) -> mujoco.MjSpec:
        """The Panda spec the task's model starts from (``mjcf.new_panda_spec``), with the
        config's solver settings (``PandaConfig.solver``)."""
        return mjcf.new_panda_spec(stiff_grip=self.stiff_grip, **self._config.solver())

    def _set_contacts(self, spec: mujoco.MjSpec, pairs: list[tuple[str, str, float]]) -> None:
        """Make ``pairs`` the only collisions (stiff contacts in a stiff-grip model)."""
        stiffness = mjcf.STIFF_CONTACT if self.stiff_grip else {}
        scene.add_pairs(spec, pairs, **stiffness)
        if self.grasp_test and self._config.impl == "warp":
            grasp.add_pad_sensors(spec, pairs, self.pad_names)

    @property
    def pad_names(self) -> tuple[str, str]:
        """Geom names of the (left, right) finger contact pads, for the task's pairs."""
        return mjcf.contact_pads(self.stiff_grip)

    # -- shared -----------------------------------------------------------------------------
    def robot_qpos(self, data: mjx.Data) -> jax.Array:
        """The Panda's 9 joint positions in ManiSkill's order."""
        return data.qpos[jnp.asarray(self._robot_qpos)]

    def tcp_pos(self, data: mjx.Data) -> jax.Array:
        """World position of the TCP site."""
        return data.site_xpos[self.idx.tcp_site]

    def is_grasping(self, data: mjx.Data, obj: int, max_angle_deg: float = 85.0) -> jax.Array:
        """ManiSkill's ``is_grasping(obj, max_angle)`` on the contact pads (``panda.grasp``)."""
        if self._pad_sensors is not None and not self.grasp_test:
            raise NotImplementedError(
                f"{type(self).__name__} calls is_grasping but has no grasp_test = True, so "
                "its impl='warp' model has no pad sensors"
            )
        return grasp.is_grasping(
            self._mjx_model, data, self.idx, obj, pads=self.pads, max_angle_deg=max_angle_deg,
            sensors=self._pad_sensors,
        )

    def _initial_data(self, qpos: jax.Array, mocap_pos=None, mocap_quat=None) -> mjx.Data:
        """A rest data at ``qpos`` (zero velocity, drives holding the pose), kinematics done.

        ``mocap_pos``/``mocap_quat`` map a mocap id to its pose; the others keep the model's.
        """
        robot_q = qpos[jnp.asarray(self._robot_qpos)]
        ctrl = jnp.concatenate([robot_q[:7], jnp.full((2,), robot.GRIPPER_HIGH)])
        data = self.make_data()
        pos, quat = data.mocap_pos, data.mocap_quat
        for i, p in (mocap_pos or {}).items():
            pos = pos.at[i].set(p)
        for i, q in (mocap_quat or {}).items():
            quat = quat.at[i].set(q)
        data = data.replace(qpos=qpos, ctrl=ctrl, mocap_pos=pos, mocap_quat=quat)
        return mjx.forward(self._mjx_model, data)

    def observe(self, data: mjx.Data) -> jax.Array:
        """ManiSkill's flat state observation: qpos 9, qvel 9, tcp_pose 7, the task's block."""
        return jnp.concatenate(
            [
                self.robot_qpos(data),
                data.qvel[jnp.asarray(self._robot_dof)],
                robot.tcp_pose(data, self.idx),
                self._extra_obs(data),
            ]
        ).astype(jnp.float32)

    def _state(self, data: mjx.Data, prev: State | None = None, bad_action=False) -> State:
        """The state of ``data``: after ``prev`` (a step), or a reset one when ``prev`` is None."""
        t = self.terms(data)
        success = t["success"].astype(jnp.float32)
        fail = jnp.asarray(t["fail"], jnp.float32)
        metrics = {"nan": jnp.float32(0.0)} if prev is None else dict(prev.metrics)
        # NaN-free metrics: nan_guard fixes reward and obs, but metrics feed episode sums.
        metrics.update(
            {f"reward/{k}": jnp.nan_to_num(t[k]).astype(jnp.float32) for k in self.reward_terms}
        )
        metrics.update(
            success=success,
            fail=fail,
            dense=jnp.nan_to_num(t["dense"]).astype(jnp.float32),
            bad_action=jnp.asarray(bad_action, jnp.float32),
        )
        reward = jnp.asarray(t["dense"] / self.max_dense, jnp.float32)
        done = episode_done(self._config, success, fail)
        info = {} if prev is None else prev.info
        return nan_guard(State(data, self.observe(data), reward, done, metrics, info))

    def reset(self, rng: jax.Array) -> State:
        """Sample ManiSkill's initial distribution and return the first state."""
        rng = jnp.asarray(rng)
        if rng.shape != (2,):
            raise ValueError(f"reset expects one PRNG key of shape (2,), got {rng.shape}")
        return self._state(self._sample(rng))

    def step(self, state: State, action: jax.Array) -> State:
        """One 0.05 s pd_joint_delta_pos control step (NaN actions are zeroed and flagged)."""
        action, bad = robot.sanitize_action(action, self.action_size)
        data = state.pipeline_state
        ctrl = robot.joint_delta_ctrl(self.robot_qpos(data), action)
        data = self.physics_step(data, ctrl)
        return self._state(data, state, bad)

    def evaluate(self, qpos: jax.Array, qvel: jax.Array | None = None, **fields) -> dict:
        """Task terms of a hand-placed state (runs ``mjx.forward``; for tests and tools)."""
        data = self.make_data()
        data = data.replace(qpos=jnp.asarray(qpos, jnp.float32), **fields)
        if qvel is not None:
            data = data.replace(qvel=jnp.asarray(qvel, jnp.float32))
        data = mjx.forward(self._mjx_model, data)
        return self.terms(data)
