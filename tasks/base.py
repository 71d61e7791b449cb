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

__all__ = [
    "PHYSICS_IMPLS",
    "MjxTask",
    "Oracle",
    "State",
    "TaskConfig",
    "episode_done",
    "nan_guard",
    "oracle",
    "require_warp",
    "warp_buffer_sizes",
    "warp_dropping_overflows",
    "warp_model",
]

# mujoco-mjx's physics backends a task can step with (``TaskConfig.impl``).
PHYSICS_IMPLS = ("jax", "warp")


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
    # mujoco-mjx's physics backend: "jax" (MJX's own JAX solver, any device) or "warp" (MuJoCo
    # Warp's kernels called from inside the same compiled graph: CUDA GPUs, or the CPU for
    # debugging; needs ``pip install "rzjax[warp]"``). Renderer, reward and PPO are the same.
    impl: str = "jax"
    # impl="warp" only: the most envs one vmapped call steps. MuJoCo Warp keeps one contact
    # buffer for all envs of a call (MJX's JAX backend allocates per env and needs no bound);
    # more envs than this can overflow it, which ``nan_guard`` turns into ended episodes.
    warp_max_envs: int = 8192

    # What each field allows beyond its type (rzjax.validate); a subclass adds its own
    # ``RULES`` (a plain class attribute, not a field) and ``__post_init__`` merges them all.
    RULES = {
        "episode_length": validate.at_least(1),
        "ctrl_dt": validate.above(0),
        "sim_dt": validate.above(0),
        "impl": validate.one_of(PHYSICS_IMPLS),
        "warp_max_envs": validate.at_least(1),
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
    counted in ``metrics['nan']`` and its reward and observation are zeroed. With
    ``impl="warp"`` a step whose contacts or constraints overflowed MuJoCo Warp's buffers
    (``mjx.Data._impl.overflow``, ``warp_dropping_overflows``) counts as such a step too.
    """
    data = state.pipeline_state
    finite = (
        jnp.all(jnp.isfinite(data.qpos))
        & jnp.all(jnp.isfinite(data.qvel))
        & jnp.all(jnp.isfinite(state.obs))
        & jnp.isfinite(state.reward)
    )
    overflow = getattr(getattr(data, "_impl", None), "overflow", None)  # warp data only
    if overflow is not None:
        finite = finite & jnp.all((overflow & warp_dropping_overflows()) == 0)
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
        if config.impl == "warp":
            require_warp()
        self._config = config
        self._mj_model = self._build_mj_model()
        self._mj_model.opt.timestep = config.sim_dt
        # impl is always explicit: left out, MJX may pick warp on its own (MJX_GPU_DEFAULT_WARP).
        self._mjx_model = (
            warp_model(self._mj_model) if config.impl == "warp"
            else mjx.put_model(self._mj_model, impl="jax")
        )
        self._warp_sizes = (
            warp_buffer_sizes(self._mj_model, config.warp_max_envs)
            if config.impl == "warp" else None
        )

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

    def make_data(self) -> mjx.Data:
        """A fresh ``mjx.Data`` of the task's model for its physics backend (``config.impl``)."""
        if self._warp_sizes is None:
            return mjx.make_data(self._mjx_model, impl="jax")
        naconmax, njmax = self._warp_sizes
        return mjx.make_data(self._mj_model, impl="warp", naconmax=naconmax, njmax=njmax)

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


def require_warp() -> None:
    """Raise a one-line ``ImportError`` unless MJX can step with MuJoCo Warp (``impl="warp"``)."""
    from mujoco.mjx import warp as mjxw  # MJX imported warp (or failed to) when it loaded

    if mjxw.WARP_INSTALLED and mjxw.mujoco_warp is not None:
        return
    try:  # the reason, which MJX only printed
        import warp  # noqa: F401

        reason = "MJX's MuJoCo Warp failed to import" if mjxw.WARP_INSTALLED else (
            "warp was installed after mujoco.mjx was imported")
    except Exception as e:  # ImportError, or RuntimeError from a broken CUDA install
        reason = f"{type(e).__name__}: {e}"
    raise ImportError(
        f"impl='warp' needs NVIDIA Warp, which is not usable here ({reason}); install it with "
        "pip install 'rzjax[warp]' or use impl='jax'"
    )


def warp_buffer_sizes(mj_model: mujoco.MjModel, max_envs: int) -> tuple[int, int]:
    """(naconmax, njmax) of MuJoCo Warp data for up to ``max_envs`` envs per vmapped call.

    Per env they are what MJX's JAX backend allocates for the same model: every contact its
    collision functions can return for every pair, and the constraint rows of all of those
    plus limits and equalities. Warp fills them with active contacts only, so neither bound is
    reached unless more than ``max_envs`` envs share one call (``naconmax`` is for all envs of
    a call together; ``njmax`` is per env).
    """
    shapes = jax.eval_shape(lambda: mjx.make_data(mj_model, impl="jax"))
    ncon = int(shapes._impl.contact.dist.shape[0])
    nefc = int(shapes._impl.efc_J.shape[0])
    return max(1, ncon) * max_envs, max(1, nefc)


def warp_dropping_overflows() -> int:
    """MuJoCo Warp's overflow bits that mean contacts or constraint rows were dropped.

    The solver's iteration limits (``ITERATIONS``, ``LS_ITERATIONS``) are left out: the tasks
    cap their Newton and line-search iterations on purpose, as MJX's JAX solver does silently.
    """
    from mujoco.mjx import warp as mjxw

    kind = mjxw.mjwp_types.OverflowType
    return int(kind.ALL & ~(kind.ITERATIONS | kind.LS_ITERATIONS))


def warp_model(mj_model: mujoco.MjModel) -> mjx.Model:
    """``mjx.put_model(impl="warp")`` that prints only the overflows that drop contacts.

    MuJoCo Warp prints a line from the device for every overflow of every step; the capped
    solver iterations (see ``warp_dropping_overflows``) would print one every step.
    """
    m = mjx.put_model(mj_model, impl="warp")
    quiet = int(m.opt._impl.warn_overflow) & warp_dropping_overflows()
    return m.replace(opt=m.opt.replace(_impl=m.opt._impl.replace(warn_overflow=quiet)))
