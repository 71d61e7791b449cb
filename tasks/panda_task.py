"""Shared reset/step plumbing of the table-top Panda tasks (push_cube, stack_cube).

A subclass builds its model, samples an initial ``mjx.Data`` and computes its task terms;
this class turns them into Brax states: the ManiSkill observation prefix (9 qpos, 9 qvel),
``reward = dense / max_dense`` (ManiSkill's default ``normalized_dense``), ``done`` on fail
(and on success only with ``terminate_on_success``, see ``TaskConfig``), every reward term as
``metrics['reward/<term>']`` and NaN handling.

Kinematic quantities (TCP, object poses) are read from ``data.xpos``/``site_xpos`` after the
last substep, i.e. they lag ``qpos`` by one physics substep (MuJoCo's ``mj_step`` semantics);
all of them lag together, so relative positions stay consistent and no extra kinematics pass
is paid per control step. ``reset`` runs a full ``mjx.forward`` so its state is exact.

Everything a reset samples that later steps need lives in ``pipeline_state`` (qpos, mocap
poses), never in ``info``, so Brax's ``AutoResetWrapper`` restores it correctly.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
from brax.envs.base import State
from mujoco import mjx

from rzjax.tasks import panda
from rzjax.tasks.base import MjxTask, episode_done, nan_guard

__all__ = ["PandaTask", "add_pairs", "pair_friction"]


def pair_friction(mu_a: float, mu_b: float) -> float:
    """PhysX's default friction combine rule (average), used for explicit MuJoCo pairs."""
    return 0.5 * (mu_a + mu_b)


def add_pairs(spec: mujoco.MjSpec, pairs: list[tuple[str, str, float]]) -> None:
    """Make ``pairs`` (geom1, geom2, friction) the only collisions of ``spec`` (condim 3)."""
    for g in spec.geoms:
        g.contype, g.conaffinity = 0, 0
    for g1, g2, mu in pairs:
        spec.add_pair(
            name=f"{g1}-{g2}",
            geomname1=g1,
            geomname2=g2,
            condim=3,
            friction=(mu, mu, 0.005, 0.0001, 0.0001),
        )


class PandaTask(MjxTask):
    """Base of the Panda table tasks; subclasses implement ``_build_mj_model``, ``_sample``,
    ``terms``, ``_extra_obs`` and ``progress`` and set ``reward_terms`` and ``max_dense``."""

    reward_terms: tuple[str, ...] = ()
    max_dense: float = 1.0

    def __init__(self, config):
        super().__init__(config)
        self.idx = panda.PandaIndices.from_model(self._mj_model)
        self._robot_qpos = tuple(self.idx.qpos)
        self._robot_dof = tuple(self.idx.dof)

    @property
    def action_size(self) -> int:
        """pd_joint_delta_pos: 7 arm joint deltas + 1 absolute gripper target."""
        return panda.ACTION_SIZE

    # -- subclass hooks ---------------------------------------------------------------------
    def _sample(self, rng: jax.Array) -> mjx.Data:
        """Initial data (positions set; ``_initial_data`` finishes it)."""
        raise NotImplementedError

    def terms(self, data: mjx.Data) -> dict[str, jax.Array]:
        """Reward terms plus ``dense``, ``success`` and ``fail`` (bools) for ``data``."""
        raise NotImplementedError

    def _extra_obs(self, data: mjx.Data) -> jax.Array:
        """The task's ``extra`` observation block (after qpos and qvel)."""
        raise NotImplementedError

    # -- shared -----------------------------------------------------------------------------
    def robot_qpos(self, data: mjx.Data) -> jax.Array:
        """The Panda's 9 joint positions in ManiSkill's order."""
        return data.qpos[jnp.asarray(self._robot_qpos)]

    def tcp_pos(self, data: mjx.Data) -> jax.Array:
        """World position of the TCP site."""
        return data.site_xpos[self.idx.tcp_site]

    def _initial_data(self, qpos: jax.Array, **fields) -> mjx.Data:
        """A rest data at ``qpos`` (zero velocity, drives holding the pose), kinematics done."""
        robot_q = qpos[jnp.asarray(self._robot_qpos)]
        ctrl = jnp.concatenate([robot_q[:7], jnp.full((2,), panda.GRIPPER_HIGH)])
        data = mjx.make_data(self._mjx_model)
        data = data.replace(qpos=qpos, ctrl=ctrl, **fields)
        return mjx.forward(self._mjx_model, data)

    def observe(self, data: mjx.Data) -> jax.Array:
        """ManiSkill's flat state observation: qpos 9, qvel 9, then the task's extra block."""
        return jnp.concatenate(
            [
                self.robot_qpos(data),
                data.qvel[jnp.asarray(self._robot_dof)],
                self._extra_obs(data),
            ]
        ).astype(jnp.float32)

    def _state(self, data, metrics, info, bad_action) -> State:
        t = self.terms(data)
        success = t["success"].astype(jnp.float32)
        fail = t["fail"].astype(jnp.float32)
        metrics = dict(metrics)
        metrics.update({f"reward/{k}": jnp.asarray(t[k], jnp.float32) for k in self.reward_terms})
        metrics.update(
            success=success,
            fail=fail,
            dense=jnp.asarray(t["dense"], jnp.float32),
            bad_action=jnp.asarray(bad_action, jnp.float32),
        )
        metrics.setdefault("nan", jnp.float32(0.0))
        reward = jnp.asarray(t["dense"] / self.max_dense, jnp.float32)
        done = episode_done(self._config, success, fail)
        state = State(data, self.observe(data), reward, done, metrics, info)
        return nan_guard(state)

    def reset(self, rng: jax.Array) -> State:
        """Sample ManiSkill's initial distribution and return the first state."""
        rng = jnp.asarray(rng)
        if rng.shape != (2,):
            raise ValueError(f"reset expects one PRNG key of shape (2,), got {rng.shape}")
        data = self._sample(rng)
        return self._state(data, {"nan": jnp.float32(0.0)}, {}, False)

    def step(self, state: State, action: jax.Array) -> State:
        """One 0.05 s pd_joint_delta_pos control step (NaN actions are zeroed and flagged)."""
        action, bad = panda.sanitize_action(action, self.action_size)
        data = state.pipeline_state
        ctrl = panda.joint_delta_ctrl(self.robot_qpos(data), action)
        data = self.physics_step(data, ctrl)
        return self._state(data, state.metrics, state.info, bad)

    def evaluate(self, qpos: jax.Array, qvel: jax.Array | None = None, **fields) -> dict:
        """Task terms of a hand-placed state (runs ``mjx.forward``; for tests and tools)."""
        data = mjx.make_data(self._mjx_model)
        data = data.replace(qpos=jnp.asarray(qpos, jnp.float32), **fields)
        if qvel is not None:
            data = data.replace(qvel=jnp.asarray(qvel, jnp.float32))
        data = mjx.forward(self._mjx_model, data)
        return self.terms(data)


def observed_state(task, data: mjx.Data, reward_terms, max_dense: float, prev: State | None = None,
                   bad_action=False) -> State:
    """State of a Panda task whose ``task._observe(data)`` returns ``(obs, terms)``.

    ``prev`` is None at reset (zero reward, not done) and the previous state in ``step``
    (reward = dense / max_dense, ``done`` per ``episode_done``; metrics and info carried over).
    """
    obs, terms = task._observe(data)
    dense = terms["dense"]
    metrics = {} if prev is None else dict(prev.metrics)
    metrics.update({f"reward/{k}": jnp.nan_to_num(terms[k]) for k in reward_terms})
    metrics.update(success=terms["success"].astype(jnp.float32), fail=jnp.float32(0.0),
                   dense=jnp.nan_to_num(dense), bad_action=jnp.asarray(bad_action, jnp.float32))
    info = {} if prev is None else dict(prev.info)
    info.update(dense=dense, normalized=dense / max_dense)
    if prev is None:
        metrics["nan"] = jnp.float32(0.0)
        return nan_guard(State(data, obs, jnp.float32(0.0), jnp.float32(0.0), metrics, info))
    return nan_guard(prev.replace(pipeline_state=data, obs=obs, reward=dense / max_dense,
                                  done=episode_done(task.config, metrics["success"], 0.0),
                                  metrics=metrics, info=info))


def delta_pos_step(task, state: State, action: jax.Array, reward_terms, max_dense: float) -> State:
    """One pd_joint_delta_pos control step of 0.05 s for a task built on ``observed_state``."""
    action, bad = panda.sanitize_action(action, task.action_size)
    data = state.pipeline_state
    ctrl = panda.joint_delta_ctrl(data.qpos[jnp.asarray(task.idx.qpos)], action)
    data = task.physics_step(data, ctrl)
    return observed_state(task, data, reward_terms, max_dense, state, bad)
