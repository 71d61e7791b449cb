"""RewardZero on a toy MJX env: reset/auto-reset bookkeeping, metrics, jit, vmap, pmap."""


import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fake_embedder import FakeEmbedder

from rzjax.reward import METRIC_KEYS, RewardZero, RewardZeroConfig
from rzjax.reward.potentials import clip_direct_potential
from rzjax.reward.shaping import completion_reward
from rzjax.tasks.point_mass import PointMass

N = 4


@pytest.fixture(scope="module")
def toy():
    return PointMass(physics="euler"), FakeEmbedder()


def _wrapped(toy, episode_length=3, **cfg):
    env, emb = toy
    config = RewardZeroConfig(resolution=16, **cfg)
    return RewardZero.create(env, clip=emb, config=config).wrap_for_training(
        env, episode_length=episode_length)


def _embed_state(env, emb, data):
    frames = jax.vmap(env.render_fn(16, 16))(data)
    return emb.embed_images(frames)


@pytest.fixture(scope="module")
def rollout(toy):
    """Reset + 5 steps of 4 envs with episode length 3 (auto-reset after step 3)."""
    wenv = _wrapped(toy)
    reset = jax.jit(wenv.reset)
    step = jax.jit(wenv.step)
    state = reset(jax.random.split(jax.random.PRNGKey(0), N))
    states = [state]
    for _ in range(5):
        state = step(state, jnp.ones((N, 2)))
        states.append(state)
    return wenv, states


def test_metrics_present_from_reset(rollout):
    _, states = rollout
    for key in METRIC_KEYS:
        assert key in states[0].metrics, key
        assert states[0].metrics[key].shape == (N,)
        assert key in states[0].info["episode_metrics"]
        assert key in states[3].metrics
    assert "success" in states[0].metrics  # the env's own metrics are kept


def test_s0_captured_at_reset(toy, rollout):
    env, emb = toy
    wenv, states = rollout
    s0 = states[0]
    e0 = _embed_state(env, emb, s0.pipeline_state)
    np.testing.assert_allclose(s0.info["rz_s0_emb"], e0, rtol=1e-5, atol=1e-6)
    goal = wenv.env.reward_zero.text.goal
    np.testing.assert_allclose(s0.metrics["potential"],
                               clip_direct_potential(e0, goal, e0, 0.7), rtol=1e-5)
    np.testing.assert_allclose(s0.metrics["reward/zero"], 0.0)


def test_s0_and_potential_restart_at_auto_reset(toy, rollout):
    env, emb = toy
    wenv, states = rollout
    s3, s4 = states[3], states[4]
    assert np.all(np.asarray(s3.done) == 1)  # episode length 3
    # AutoReset swapped the cached first state in; its embedding is the stored s0.
    first = s3.info["first_pipeline_state"]
    np.testing.assert_allclose(s3.pipeline_state.qpos, first.qpos)
    np.testing.assert_allclose(s4.info["rz_s0_emb"], _embed_state(env, emb, first), rtol=1e-5,
                               atol=1e-6)
    # Step 4 is the first step of the new episode: Phi_{t-1} is Phi(s0), not Phi of step 3.
    phi4 = s4.metrics["potential"]
    c = RewardZeroConfig()  # the wrapper's settings: the config's defaults
    shaping = dict(r_base=c.r_base, beta=c.beta, tau=c.tau, k=c.k)
    expected, _ = completion_reward(phi4, states[0].metrics["potential"], **shaping)
    np.testing.assert_allclose(s4.metrics["reward/zero"], expected, rtol=1e-5, atol=1e-6)
    # Mid-episode steps use the previous step's potential.
    expected2, _ = completion_reward(states[2].metrics["potential"], states[1].metrics["potential"],
                                     **shaping)
    np.testing.assert_allclose(states[2].metrics["reward/zero"], expected2, rtol=1e-5, atol=1e-6)
    # The reward PPO sees is r_env + w * R.
    np.testing.assert_allclose(s4.reward, s4.metrics["reward/env"] + s4.metrics["reward/zero"],
                               rtol=1e-6)
    # Episode sums restart too: after the reset only step 4 is in the running sums.
    np.testing.assert_allclose(s4.info["episode_metrics"]["reward/zero"],
                               s4.metrics["reward/zero"], rtol=1e-5, atol=1e-7)


def test_interval_holds_potential(toy):
    wenv = _wrapped(toy, episode_length=100, potential="oracle", interval=3, beta=0.0)
    state = jax.jit(wenv.reset)(jax.random.split(jax.random.PRNGKey(1), N))
    step = jax.jit(wenv.step)
    phis, rz = [np.asarray(state.metrics["potential"])], []
    for _ in range(6):
        state = step(state, jnp.ones((N, 2)))
        phis.append(np.asarray(state.metrics["potential"]))
        rz.append(np.asarray(state.metrics["reward/zero"]))
    # recomputed at global steps 3 and 6 only
    np.testing.assert_allclose(phis[1], phis[0])
    np.testing.assert_allclose(phis[2], phis[0])
    assert np.all(phis[3] > phis[0])
    np.testing.assert_allclose(phis[4], phis[3])
    np.testing.assert_allclose(rz[0], 0.0)
    np.testing.assert_allclose(rz[2], phis[3] - phis[0], rtol=1e-5)
    np.testing.assert_allclose(rz[3], 0.0)


def test_step_traces_once(toy):
    env, emb = toy
    traces = []
    render = env.render_fn(16, 16)

    def counting_render(data):
        traces.append(1)
        return render(data)

    venv = RewardZero.create(env, clip=emb, render_fn=counting_render,
                             config=RewardZeroConfig(resolution=16, interval=2)
                             ).wrap_for_training(env, episode_length=5)
    state = jax.jit(venv.reset)(jax.random.split(jax.random.PRNGKey(0), N))
    n_reset = len(traces)
    step = jax.jit(venv.step)
    for _ in range(4):
        state = step(state, jnp.zeros((N, 2)))
    assert len(traces) - n_reset == 1  # one trace of step; the cond branch traced once


def test_zero_mode_and_weight(toy):
    wenv = _wrapped(toy, mode="zero")
    state = jax.jit(wenv.reset)(jax.random.split(jax.random.PRNGKey(0), N))
    state = jax.jit(wenv.step)(state, jnp.ones((N, 2)))
    np.testing.assert_allclose(state.reward, state.metrics["reward/zero"])
    wenv2 = _wrapped(toy, weight=3.0, potential="oracle")
    s = jax.jit(wenv2.reset)(jax.random.split(jax.random.PRNGKey(0), N))
    s = jax.jit(wenv2.step)(s, jnp.ones((N, 2)))
    np.testing.assert_allclose(s.reward, s.metrics["reward/env"] + 3 * s.metrics["reward/zero"],
                               rtol=1e-6)


def test_works_under_vmap_and_pmap(toy):
    wenv = _wrapped(toy, interval=2)
    keys = jax.random.split(jax.random.PRNGKey(0), 2 * N).reshape(2, N, 2)
    vstate = jax.jit(jax.vmap(wenv.reset))(keys)
    vstate = jax.jit(jax.vmap(wenv.step))(vstate, jnp.ones((2, N, 2)))
    single = jax.jit(wenv.step)(jax.jit(wenv.reset)(keys[1]), jnp.ones((N, 2)))
    np.testing.assert_allclose(vstate.reward[1], single.reward, rtol=1e-5, atol=1e-6)
    pkeys = keys[:1]  # one CPU device here; tests/test_multidevice.py covers 4
    pstate = jax.pmap(wenv.reset)(pkeys)
    pstate = jax.pmap(wenv.step)(pstate, jnp.ones((1, N, 2)))
    np.testing.assert_allclose(pstate.reward[0], vstate.reward[0], rtol=1e-5, atol=1e-6)


def test_bad_inputs_raise(toy):
    env, emb = toy
    with pytest.raises(ValueError, match="batched"):
        jax.eval_shape(RewardZero.create(env, clip=emb, config=RewardZeroConfig(resolution=16))
                       .wrap(env).reset, jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match="CLIP"):
        RewardZero.create(env)
    with pytest.raises(ValueError, match="caption_fn"):
        RewardZero.create(env, clip=emb, config=RewardZeroConfig(potential="caption"))
    with pytest.raises(TypeError, match="clip must be"):
        RewardZero.create(env, clip=object())


def test_caption_and_vlmrm_potentials_run(toy):
    env, emb = toy

    def caption_fn(frames):
        bright = jnp.mean(frames, axis=(1, 2, 3)) > 100
        return jnp.where(bright[:, None], 7, 3) * jnp.ones((frames.shape[0], 77), jnp.int32)

    for cfg, kw in [
        (RewardZeroConfig(resolution=16, potential="caption"), {"caption_fn": caption_fn}),
        (RewardZeroConfig(resolution=16, potential="vlmrm", baseline_prompts=("a dot",)), {}),
    ]:
        venv = RewardZero.create(env, clip=emb, config=cfg, **kw).wrap_for_training(env, 3)
        s = jax.jit(venv.reset)(jax.random.split(jax.random.PRNGKey(0), N))
        s = jax.jit(venv.step)(s, jnp.ones((N, 2)))
        assert np.all(np.isfinite(s.reward))


def test_prompt_ensemble_and_chunking(toy):
    env, emb = toy
    cfg = RewardZeroConfig(resolution=16, chunk_size=2)
    goal = ["the dot is on the right", "a dot far right"]
    venv = RewardZero.create(env, clip=emb, config=cfg, goal=goal).wrap_for_training(env, 3)
    full = RewardZero.create(env, clip=emb, config=RewardZeroConfig(resolution=16),
                             goal=goal).wrap_for_training(env, 3)
    keys = jax.random.split(jax.random.PRNGKey(0), N)
    a = jax.jit(venv.step)(jax.jit(venv.reset)(keys), jnp.ones((N, 2)))
    b = jax.jit(full.step)(jax.jit(full.reset)(keys), jnp.ones((N, 2)))
    np.testing.assert_allclose(a.reward, b.reward, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="chunk_size"):
        bad = RewardZero.create(env, clip=emb, config=RewardZeroConfig(
            resolution=16, chunk_size=3)).wrap_for_training(env)
        jax.eval_shape(bad.reset, keys)


_SHADOW_XML = """
<mujoco>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1" castshadow="true"/>
    <geom type="plane" size="1 1 0.1" rgba="0.8 0.8 0.8 1"/>
    <body pos="0 0 0.3"><freejoint/><geom type="sphere" size="0.1" rgba="1 0 0 1"/></body>
  </worldbody>
</mujoco>
"""


def test_shadows_option_reaches_the_renderer():
    import mujoco
    from mujoco import mjx

    from rzjax import render as rzr
    from rzjax.reward.reward_zero import resolve_render_fn

    class Scene:  # the camera path needs only env.mj_model
        mj_model = mujoco.MjModel.from_xml_string(_SHADOW_XML)

    m = Scene.mj_model
    d = mjx.put_data(m, mujoco.MjData(m))
    d = mjx.forward(mjx.put_model(m), d)
    cam = rzr.lookat_camera((0.0, -1.2, 1.2), (0.0, 0.0, 0.0))
    lit = np.asarray(resolve_render_fn(Scene(), None, cam, 32, True)(d))
    flat = np.asarray(resolve_render_fn(Scene(), None, cam, 32, False)(d))
    opts = rzr.RenderOptions(shadows=False)
    ref = np.asarray(rzr.render(rzr.build_scene(m, opts), d, cam, 32, 32, opts))
    np.testing.assert_array_equal(flat, ref)
    assert (lit.astype(int).sum(-1) < flat.astype(int).sum(-1) - 30).sum() > 5  # a shadow


def test_shadows_off_needs_a_render_fn_that_takes_options(toy):
    env, emb = toy
    with pytest.raises(ValueError, match="shadows=False"):
        RewardZero.create(env, clip=emb, config=RewardZeroConfig(resolution=16, shadows=False))
    with pytest.raises(ValueError, match="shadows"):
        RewardZeroConfig(shadows="no")
