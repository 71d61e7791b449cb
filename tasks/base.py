"""Shared machinery of every rzjax task: a Brax env over one MJX model, stepped at 20 Hz."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
from brax.envs.base import Env, State
from mujoco import mjx

from rzjax import validate

__all__ = ["MjxTask", "Oracle", "State", "TaskConfig", "episode_done", "nan_guard", "oracle"]


class Oracle(NamedTuple):
    """A scripted solver: ``init(state) -> ostate``, ``act(ostate, state) -> (action, ostate)``.

    Both are pure JAX, so a rollout is a ``lax.scan`` and batches are a ``vmap``.
    """

    init: Callable[[State], Any]
    act: Callable[[Any, State], tuple[jax.Array, Any]]


def oracle(task: MjxTask) -> Oracle:
    """The scripted solver of ``task`` (its ``make_oracle()``)."""
    return task.make_oracle()


@dataclasses.dataclass(frozen=True)
class TaskConfig:
    """Settings every task shares; tasks subclass this with their own fields."""

    episode_length: int = 50
    ctrl_dt: float = 0.05  # ManiSkill's 20 Hz control period.
    sim_dt: float = 0.005  # MJX-stable physics step; ManiSkill's PhysX used 0.01 s.
    # ManiSkill ends an episode on success, but its PPO then bootstraps V(final obs) as if the
    # episode went on. Brax PPO bootstraps nothing after a non-truncation ``done``, so ending on
    # success makes a success worth one step of reward while hovering next to it pays every
    # step, so PPO learns to hover. By default success therefore does not end the
    # episode (ManiSkill's ``ignore_terminations`` semantics, as in its evaluation): only
    # ``fail``, a physics NaN or the time limit do. True restores ManiSkill's terminations.
    terminate_on_success: bool = False

    # What each field allows beyond its type (rzjax.validate); a subclass adds its own
    # ``RULES`` (a plain class attribute, not a field) and ``__post_init__`` merges them all.
    RULES = {
        "episode_length": validate.at_least(1),
        "ctrl_dt": validate.above(0),
        "sim_dt": validate.above(0),
    }

    def __post_init__(self):
        rules: dict = {}
        for cls in reversed(type(self).__mro__):
            rules.update(vars(cls).get("RULES", {}))
        validate.check_fields(self, rules)
        if self.sim_dt > self.ctrl_dt:
            validate.fail(self, "sim_dt", f"must be in (0, ctrl_dt={self.ctrl_dt}]")
        # The physics runs n_substeps whole steps per control step; any remainder would make the
        # simulated control period differ from ctrl_dt (which the oracles and rewards assume).
        if abs(self.n_substeps * self.sim_dt - self.ctrl_dt) > 1e-9:
            validate.fail(self, "sim_dt",
                          f"ctrl_dt={self.ctrl_dt} must be a whole multiple of it "
                          f"(e.g. sim_dt={self.ctrl_dt / max(1, self.n_substeps):g})")

    @property
    def n_substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.ctrl_dt / self.sim_dt))


def episode_done(config: TaskConfig, success: jax.Array, fail: jax.Array) -> jax.Array:
    """``done`` of a step: ``fail``, or ``success | fail`` with ``config.terminate_on_success``."""
    success = jnp.asarray(success, jnp.float32)
    fail = jnp.asarray(fail, jnp.float32)
    return jnp.maximum(success, fail) if config.terminate_on_success else fail


def nan_guard(state: State) -> State:
    """End the episode and zero reward/obs where physics or observations went non-finite.

    A NaN must never reach PPO: the step is marked done (so auto-reset replaces the data),
    counted in ``metrics['nan']`` and its reward and observation are zeroed.
    """
    data = state.pipeline_state
    finite = (
        jnp.all(jnp.isfinite(data.qpos))
        & jnp.all(jnp.isfinite(data.qvel))
        & jnp.all(jnp.isfinite(state.obs))
        & jnp.isfinite(state.reward)
    )
    bad = ~finite
    metrics = dict(state.metrics)
    metrics["nan"] = jnp.maximum(metrics.get("nan", 0.0), bad.astype(jnp.float32))
    return state.replace(
        obs=jnp.where(bad, jnp.zeros_like(state.obs), jnp.nan_to_num(state.obs)),
        reward=jnp.where(bad, 0.0, state.reward),
        done=jnp.where(bad, 1.0, state.done),
        metrics=metrics,
    )


class MjxTask(Env):
    """Base class: owns the MjModel/mjx.Model pair, substepping, NaN guard and rendering.

    Subclasses set ``name``, ``goal``, ``camera`` and ``config_class`` (their frozen
    ``TaskConfig`` subclass) and implement ``_build_mj_model``, ``reset``, ``step``,
    ``progress``, ``action_size`` and ``make_oracle`` (which returns
    ``rzjax.tasks.<name>_oracle.oracle(self)``). The state is Brax's ``State`` whose
    ``pipeline_state`` is the ``mjx.Data``, so Brax's training wrappers work unchanged.
    """

    name: str = ""
    goal: str = ""
    camera: str = ""
    config_class: type[TaskConfig] = TaskConfig

    def __init__(self, config: TaskConfig):
        if not isinstance(config, self.config_class):
            raise TypeError(
                f"{type(self).__name__} needs a {self.config_class.__name__}, got "
                f"{type(config).__name__}; build one with rzjax.tasks.make({self.name!r}, ...)"
            )
        self._config = config
        self._mj_model = self._build_mj_model()
        self._mj_model.opt.timestep = config.sim_dt
        self._mjx_model = mjx.put_model(self._mj_model)

    # -- to implement ------------------------------------------------------------------
    def _build_mj_model(self) -> mujoco.MjModel:
        raise NotImplementedError

    def progress(self, state: State) -> jax.Array:
        """Ground-truth completion in [0, 1]."""
        raise NotImplementedError

    def make_oracle(self) -> Oracle:
        """The task's scripted solver (see ``Oracle``)."""
        raise NotImplementedError(f"task {self.name!r} has no oracle")

    # -- shared ----------------------------------------------------------------------------
    @property
    def config(self) -> TaskConfig:
        """The task's frozen configuration."""
        return self._config

    @property
    def mj_model(self) -> mujoco.MjModel:
        """The host MuJoCo model (for rendering references and viewers)."""
        return self._mj_model

    @property
    def mjx_model(self) -> mjx.Model:
        """The device model used in reset/step."""
        return self._mjx_model

    @property
    def episode_length(self) -> int:
        """Control steps per episode (ManiSkill's max_episode_steps)."""
        return self._config.episode_length

    @property
    def dt(self) -> float:
        """Control period in seconds."""
        return self._config.ctrl_dt

    @property
    def observation_size(self) -> int:
        """Length of the flat state observation."""
        rng = jax.random.PRNGKey(0)
        return int(jax.eval_shape(self.reset, rng).obs.shape[-1])

    @property
    def backend(self) -> str:
        """Brax backend name."""
        return "mjx"

    def physics_step(self, data: mjx.Data, ctrl: jax.Array) -> mjx.Data:
        """Hold ``ctrl`` constant for one control period of MJX substeps."""
        data = data.replace(ctrl=ctrl)

        def body(d, _):
            return mjx.step(self._mjx_model, d), None

        data, _ = jax.lax.scan(body, data, None, length=self._config.n_substeps)
        return data

    def render_fn(
        self, height: int = 224, width: int = 224, options: Any = None
    ) -> Callable[[mjx.Data], jax.Array]:
        """A pure ``mjx.Data -> uint8[H, W, 3]`` renderer of this task's camera."""
        from rzjax import render as rzr  # local: rendering is optional for state-only use

        opts = options if options is not None else rzr.RenderOptions()
        scene = rzr.build_scene(self._mj_model, opts)
        camera = self.camera

        def fn(data: mjx.Data) -> jax.Array:
            return rzr.render(scene, data, camera, height, width, opts)

        return fn
