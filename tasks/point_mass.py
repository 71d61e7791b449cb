"""The point_mass toy of the env table (``rzjax.tasks.make("point_mass")``): an MJX point mass.

A small stand-in for the CLI, docs, tests and CPU benchmarks. ``PointMass`` is a plain Brax
env (not an ``MjxTask``) with its own pure render function, so it is also the worked example of
wrapping an env of your own. Like every env of the table it is built from a frozen config
(``PointMassConfig``), and its ``episode_length`` is that config's field.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
from brax.envs.base import Env, State
from mujoco import mjx

from rzjax import validate

__all__ = ["PHYSICS", "PointMass", "PointMassConfig"]

# "mjx": mjx.step; "euler": the same dynamics integrated in closed form (compiles in seconds).
PHYSICS = ("mjx", "euler")

_XML = """
<mujoco model="point_mass">
  <option timestep="0.01"/>
  <worldbody>
    <body name="mass">
      <joint name="x" type="slide" axis="1 0 0" damping="2"/>
      <joint name="y" type="slide" axis="0 1 0" damping="2"/>
      <geom type="sphere" size="0.02" mass="0.1"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="x" gear="1" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="y" gear="1" ctrlrange="-1 1" ctrllimited="true"/>
  </actuator>
</mujoco>
"""


@dataclasses.dataclass(frozen=True)
class PointMassConfig:
    """The toy's settings: its target, physics and episode."""

    target: tuple[float, float] = (0.3, 0.0)  # metres, in the plane
    n_substeps: int = 5  # physics steps per control step
    physics: str = "mjx"  # one of PHYSICS
    # As in the rzjax tasks, success ends the episode only when this is True (Brax PPO
    # bootstraps nothing after such a ``done``).
    terminate_on_success: bool = False
    episode_length: int = 50  # control steps per episode

    RULES = {
        "target": validate.ANY,  # any point of the plane (the render shows [-0.4, 0.4]^2)
        "n_substeps": validate.at_least(1),
        "physics": validate.one_of(PHYSICS),
        "episode_length": validate.at_least(1),
    }

    def __post_init__(self):
        validate.check_fields(self, self.RULES)


class PointMass(Env):
    """Push a point mass from near the origin to ``config.target`` (5 physics substeps a step).

    ``PointMass(config)`` or ``PointMass(**fields)`` (keyword overrides of ``PointMassConfig``).
    ``physics="mjx"`` steps with ``mjx.step``; ``physics="euler"`` integrates the same dynamics
    (mass 0.1, damping 2) analytically inside the ``mjx.Data``, which compiles in a fraction of
    the time (CPU tests; the env table builds the toy with it).
    """

    goal = "the dot is at the right edge of the image"
    config_class = PointMassConfig

    def __init__(self, config: PointMassConfig | None = None, **overrides):
        config = dataclasses.replace(config or PointMassConfig(), **overrides)
        self._config = config
        self._mj_model = mujoco.MjModel.from_xml_string(_XML)
        self._mjx_model = mjx.put_model(self._mj_model, impl="jax")
        self._target = jnp.asarray(config.target, jnp.float32)
        self._n_substeps = config.n_substeps
        self._physics = config.physics
        self._terminate_on_success = config.terminate_on_success

    def _substep(self, _, d: mjx.Data) -> mjx.Data:
        if self._physics == "mjx":
            return mjx.step(self._mjx_model, d)
        dt = self._mj_model.opt.timestep
        qvel = d.qvel + dt * (d.ctrl / 0.1 - 20.0 * d.qvel)
        return d.replace(qvel=qvel, qpos=d.qpos + dt * qvel, time=d.time + dt)

    @property
    def config(self) -> PointMassConfig:
        """The toy's frozen configuration."""
        return self._config

    @property
    def episode_length(self) -> int:
        """Control steps per episode (``config.episode_length``)."""
        return self._config.episode_length

    @property
    def observation_size(self) -> int:
        """qpos, qvel, target."""
        return 6

    @property
    def action_size(self) -> int:
        """Two motor forces."""
        return 2

    @property
    def backend(self) -> str:
        """Brax backend label."""
        return "mjx"

    @property
    def mj_model(self) -> mujoco.MjModel:
        """The host MuJoCo model."""
        return self._mj_model

    def _obs(self, data: mjx.Data) -> jax.Array:
        return jnp.concatenate([data.qpos, data.qvel, self._target])

    def _dist(self, data: mjx.Data) -> jax.Array:
        return jnp.linalg.norm(data.qpos[:2] - self._target)

    def reset(self, rng: jax.Array) -> State:
        """Start within 5 cm of the origin, at rest."""
        qpos = jax.random.uniform(rng, (2,), minval=-0.05, maxval=0.05)
        data = mjx.make_data(self._mjx_model, impl="jax").replace(qpos=qpos)
        if self._physics == "mjx":
            data = mjx.forward(self._mjx_model, data)
        zero = jnp.zeros(())
        metrics = {"success": zero, "reward/dist": zero}
        return State(data, self._obs(data), zero, zero, metrics, {})

    def step(self, state: State, action: jax.Array) -> State:
        """Apply the force for ``n_substeps`` physics steps; success within 3 cm."""
        data = state.pipeline_state.replace(ctrl=jnp.clip(action, -1.0, 1.0))
        data = jax.lax.fori_loop(0, self._n_substeps, self._substep, data)
        dist = self._dist(data)
        success = (dist < 0.03).astype(jnp.float32)
        reward = 1.0 - jnp.tanh(5.0 * dist)
        metrics = dict(state.metrics)  # keep keys outer wrappers added (e.g. Brax's EvalWrapper)
        metrics.update({"success": success, "reward/dist": reward})
        done = success if self._terminate_on_success else jnp.zeros_like(success)
        return state.replace(pipeline_state=data, obs=self._obs(data), reward=reward,
                             done=done, metrics=metrics)

    def progress(self, state: State) -> jax.Array:
        """1 at the target, 0 at 0.3 m or farther."""
        return jnp.clip(1.0 - self._dist(state.pipeline_state) / 0.3, 0.0, 1.0)

    def oracle_action(self, state: State) -> jax.Array:
        """A proportional controller that drives the mass to the target."""
        return jnp.clip(20.0 * (self._target - state.pipeline_state.qpos[:2]), -1.0, 1.0)

    def render_fn(self, height: int = 32, width: int = 32):
        """A pure ``mjx.Data -> uint8[H, W, 3]`` top view: a bright disc on a grey floor."""
        from rzjax.render import check_resolution  # same size limit as the real renderer

        check_resolution(height, width)
        ys, xs = jnp.meshgrid(
            jnp.linspace(0.4, -0.4, height), jnp.linspace(-0.4, 0.4, width), indexing="ij"
        )

        def fn(data: mjx.Data) -> jax.Array:
            px, py = data.qpos[0], data.qpos[1]
            blob = jnp.exp(-((xs - px) ** 2 + (ys - py) ** 2) / (2 * 0.03**2))
            img = jnp.stack([0.3 + 0.7 * blob, 0.3 + 0.5 * blob, 0.3 * (1 - blob)], axis=-1)
            return (jnp.clip(img, 0.0, 1.0) * 255).astype(jnp.uint8)

        return fn
