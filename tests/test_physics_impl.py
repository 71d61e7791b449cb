"""The physics backend of a task (``TaskConfig.impl``): validation, refusal without NVIDIA Warp,
the Warp buffer sizes, the pad contact sensors Warp's grasp test reads, and (where warp-lang is
installed) Warp steps against C MuJoCo."""

from __future__ import annotations

import sys

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from mujoco.mjx import warp as mjxw

import rzjax.tasks as tasks
from rzjax.tasks import scene
from rzjax.tasks.base import MjxTask, TaskConfig, warp_buffer_sizes
from rzjax.tasks.panda import grasp


@pytest.mark.parametrize(
    "fields, message",
    [
        ({"impl": "mjx"}, r"\.impl='mjx': must be one of 'jax', 'warp'$"),
        ({"impl": None}, r"\.impl=None: must be one of 'jax', 'warp'$"),
        ({"impl": "Warp"}, r"\.impl='Warp': must be one of"),
        ({"warp_max_envs": 0}, r"\.warp_max_envs=0: must be an int >= 1$"),
        ({"warp_max_envs": True}, r"\.warp_max_envs=True: must be an int >= 1$"),
        ({"warp_max_envs": 4096.0}, r"\.warp_max_envs=4096.0: must be an int >= 1$"),
    ],
)
def test_every_task_config_checks_its_backend(fields, message):
    with pytest.raises(ValueError, match="^TaskConfig" + message):
        TaskConfig(**fields)
    for name in tasks.names(MjxTask):
        cls = type(tasks.default_config(name))
        with pytest.raises(ValueError, match=f"^{cls.__name__}" + message):
            cls(**fields)


def test_jax_backend_is_the_default_and_explicit():
    env = tasks.make("push_cube")
    assert env.config.impl == "jax"
    assert env.mjx_model.impl == mjx.Impl.JAX
    assert env.make_data().impl == mjx.Impl.JAX
    assert env._pad_sensors is None and env.mj_model.nsensor == 0  # JAX models get no sensors


def test_warp_is_refused_where_it_cannot_be_imported(monkeypatch):
    monkeypatch.setattr(mjxw, "WARP_INSTALLED", False)
    monkeypatch.setitem(sys.modules, "warp", None)  # `import warp` raises ImportError
    for name in tasks.names(MjxTask):
        with pytest.raises(ImportError) as err:
            tasks.make(name, impl="warp")
        msg = str(err.value)
        assert "\n" not in msg
        assert msg.startswith("impl='warp' needs NVIDIA Warp, which is not usable here")
        assert "pip install 'rzjax[warp]'" in msg and "impl='jax'" in msg
    assert tasks.make("push_cube").mjx_model.impl == mjx.Impl.JAX  # jax is unaffected


def test_warp_task_runs_or_is_refused_here_never_steps_with_jax():
    """Whatever this machine has installed, impl="warp" gives MuJoCo Warp physics (warp-lang
    runs on the CPU too) or one ImportError line; it never quietly builds a JAX-backend task."""
    usable = mjxw.WARP_INSTALLED and mjxw.mujoco_warp is not None
    try:
        env = tasks.make("push_cube", impl="warp")
    except ImportError as err:
        msg = str(err)
        assert not usable, f"refused although MJX's MuJoCo Warp imported: {msg}"
        assert "\n" not in msg and msg.startswith("impl='warp' needs NVIDIA Warp")
        return
    assert usable
    assert env.config.impl == "warp" and env.mjx_model.impl == mjx.Impl.WARP
    assert env.make_data().impl == mjx.Impl.WARP
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))  # MJX forward, on Warp's kernels
    assert state.pipeline_state.impl == mjx.Impl.WARP
    assert np.all(np.isfinite(np.asarray(state.obs))) and float(state.metrics["nan"]) == 0.0


def test_warp_buffers_hold_every_contact_of_every_env():
    m = tasks.make("stack_cube").mj_model
    one, njmax = warp_buffer_sizes(m, 1)
    assert warp_buffer_sizes(m, 4096) == (4096 * one, njmax)  # contacts shared, rows per env
    assert one >= m.npair  # at least one contact per collision pair
    assert njmax >= 3 * one  # condim-3 contacts: >= 3 constraint rows each


def _pad_scene(with_sensors: bool) -> mujoco.MjModel:
    """A box ("obj") resting on a box ("pad") on the floor, both pairs listed explicitly."""
    spec = mujoco.MjSpec.from_string("""<mujoco><option cone="pyramidal"/><worldbody>
      <geom name="floor" type="plane" size="1 1 .1"/>
      <body pos="0 0 .05"><freejoint/><geom name="pad" type="box" size=".05 .05 .05"/></body>
      <body pos=".01 0 .151"><freejoint/><geom name="obj" type="box" size=".03 .03 .03"
        mass="0.5"/></body></worldbody></mujoco>""")
    pairs = [("floor", "pad", 0.8), ("pad", "obj", 0.8)]
    scene.add_pairs(spec, pairs)
    if with_sensors:
        grasp.add_pad_sensors(spec, pairs, ("pad",))
    return spec.compile()


def test_pad_sensors_give_the_contact_list_forces():
    m, m0 = _pad_scene(True), _pad_scene(False)
    sensors = grasp.pad_sensors(m)
    pad, obj, floor = (m.geom(n).id for n in ("pad", "obj", "floor"))
    assert set(sensors) == {(pad, obj), (pad, floor)}
    d, d0 = mujoco.MjData(m), mujoco.MjData(m0)
    for _ in range(300):  # settle: the object presses on the pad with its weight
        mujoco.mj_step(m, d)
    d0.qpos[:], d0.qvel[:] = d.qpos, d.qvel
    mujoco.mj_forward(m, d)
    mx0 = mjx.put_model(m0)
    dx0 = jax.jit(mjx.forward)(mx0, mjx.put_data(m0, d0))
    for other in (obj, floor):
        sensed = d.sensordata[sensors[(pad, other)]:][:3]
        listed = np.asarray(grasp.contact_force_on(mx0, dx0, pad, other))
        np.testing.assert_allclose(sensed, listed, atol=2e-3 * np.abs(listed).max())
    # The object's weight (0.5 kg) pushes the pad down.
    np.testing.assert_allclose(d.sensordata[sensors[(pad, obj)]:][:3], [0, 0, -4.905], atol=0.02)


@pytest.mark.skipif(not mjxw.WARP_INSTALLED, reason="warp-lang not installed "
                    "(pip install 'rzjax[warp]'); its refusal is tested above")
def test_warp_steps_like_mujoco():
    """Batched Warp control steps of push_cube, each replayed by C MuJoCo from the same state
    and control: the same physics (MJX's JAX solver is no reference here: from one such state
    its Panda wrist ends 0.05 rad away from both, see docs/training.md)."""
    env = tasks.make("push_cube", impl="warp")
    assert env.mjx_model.impl == mjx.Impl.WARP
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    actions = jax.random.uniform(jax.random.PRNGKey(1), (3, 2, 8), minval=-1.0, maxval=1.0)

    def roll(keys):
        states = [jax.vmap(env.reset)(keys)]
        for a in actions:
            states.append(jax.vmap(env.step)(states[-1], a))
        return [(s.pipeline_state.qpos, s.pipeline_state.qvel, s.pipeline_state.ctrl,
                 s.metrics["nan"]) for s in states]

    states = jax.device_get(jax.jit(roll)(keys))
    m, d = env.mj_model, mujoco.MjData(env.mj_model)
    for (qpos, qvel, _, _), (qpos1, _, ctrl1, nan1) in zip(states, states[1:], strict=False):
        assert not np.any(nan1)
        for i in range(len(keys)):
            d.qpos[:], d.qvel[:], d.ctrl[:] = qpos[i], qvel[i], ctrl1[i]
            for _ in range(env.config.n_substeps):
                mujoco.mj_step(m, d)
            # The Panda's joints to float32 rounding; the cube, settling on the table, to
            # 1 mm (Warp and C MuJoCo rested it 0.3 mm apart in one step of this rollout).
            np.testing.assert_allclose(qpos1[i][:9], d.qpos[:9], atol=1e-5)
            np.testing.assert_allclose(qpos1[i], d.qpos, atol=1e-3)


@pytest.mark.skipif(not mjxw.WARP_INSTALLED, reason="warp-lang not installed "
                    "(pip install 'rzjax[warp]'); Warp data is the only data with overflow bits")
def test_nan_guard_ends_steps_that_dropped_contacts_only():
    from types import SimpleNamespace

    from rzjax.tasks.base import State, nan_guard

    kind = mjxw.mjwp_types.OverflowType

    def guarded(bits):
        data = SimpleNamespace(qpos=jnp.zeros(3), qvel=jnp.zeros(3),
                               _impl=SimpleNamespace(overflow=jnp.int32(bits)))
        s = State(data, jnp.ones(4), jnp.float32(1.0), jnp.float32(0.0), {}, {})
        return nan_guard(s)

    capped = guarded(kind.ITERATIONS | kind.LS_ITERATIONS)  # the tasks cap iterations on purpose
    assert float(capped.done) == 0.0 and float(capped.reward) == 1.0
    for bits in (kind.NARROWPHASE, kind.BROADPHASE, kind.NEFC, kind.NARROWPHASE | kind.ITERATIONS):
        dropped = guarded(bits)
        assert float(dropped.done) == 1.0 and float(dropped.reward) == 0.0
        assert float(dropped.metrics["nan"]) == 1.0
