"""The completion bonus's threshold (absolute vs relative tau), its calibration, the oracle
rescale, and the per-episode Phi / sigma statistics the wrapper logs (toy env, CPU, seconds)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.training import logger as brax_logger
from fake_embedder import FakeEmbedder

from rzjax.callbacks import potential_text, threshold_text
from rzjax.reward import RewardZero, RewardZeroConfig, shaping
from rzjax.reward.calibration import measure_span, span_of_potentials
from rzjax.reward.potentials import clip_direct_potential
from rzjax.reward.wrapper import EPISODE_STAT_KEYS
from rzjax.tasks.point_mass import PointMass

# CLIP-direct's range (the synthetic potential): start -0.15, goal +0.05.
START, GOAL = -0.15, 0.05


def _sigma(cfg, phi, phi0):
    tau, k = shaping.threshold(jnp.float32(phi0), tau_mode=cfg.tau_mode, tau=cfg.tau, k=cfg.k,
                               span=cfg.tau_span)
    return float(shaping.activation(jnp.float32(phi), tau, k))


def test_calibrated_tau_fires_in_clip_direct_range_absolute_does_not():
    span = span_of_potentials([START], [GOAL])
    assert span == pytest.approx(0.2)
    rel = RewardZeroConfig(tau_mode="relative", tau_span=span)  # tau, k: the paper's 0.7, 10
    assert _sigma(rel, START, START) < 0.1
    assert _sigma(rel, GOAL, START) > 0.5
    ab = RewardZeroConfig()
    assert ab.tau_mode == "absolute" and ab.tau == 0.7
    assert _sigma(ab, START, START) < 0.002 and _sigma(ab, GOAL, START) < 0.002
    # relative on a [0, 1] potential that starts at 0 is the paper's absolute activation
    unit = RewardZeroConfig(tau_mode="relative", tau_span=1.0)
    for phi in (0.0, 0.3, 0.7, 1.0):
        assert _sigma(unit, phi, 0.0) == pytest.approx(_sigma(ab, phi, 0.0), abs=1e-6)


def test_span_refuses_a_potential_that_does_not_rise():
    with pytest.raises(ValueError, match="must be > 0"):
        span_of_potentials([0.1, 0.2], [0.1, 0.15])
    with pytest.raises(ValueError, match="one of each"):
        span_of_potentials([0.1], [0.2, 0.3])


@pytest.mark.parametrize("kwargs, names", [
    (dict(tau_mode="fraction"), "tau_mode='fraction'"),
    (dict(tau_span=0.0), "tau_span=0.0"),
    (dict(tau_span=float("nan")), "tau_span=nan"),
    (dict(tau_span=True), "tau_span=True"),
    (dict(oracle_start=1.0, oracle_goal=0.5), "oracle_goal=0.5"),
    (dict(oracle_goal=float("inf")), "oracle_goal=inf"),
])
def test_config_validation(kwargs, names):
    with pytest.raises(ValueError, match=names.replace("(", r"\(")):
        RewardZeroConfig(**kwargs)


def _batched(state):
    """The state without its unbatched bookkeeping (info, metrics), to vmap a per-env fn."""
    return state.replace(info={}, metrics={})


def _oracle_rollout(cfg, steps=40, n=4):
    env = PointMass(physics="euler")
    wenv = RewardZero.create(env, config=cfg).wrap_for_training(env, episode_length=1000)
    state = jax.jit(wenv.reset)(jax.random.split(jax.random.PRNGKey(0), n))
    first = state

    def body(s, _):
        a = jax.vmap(env.oracle_action)(_batched(s))
        return wenv.step(s, a), None

    state, _ = jax.jit(lambda s: jax.lax.scan(body, s, None, length=steps))(state)
    return wenv, first, state


def test_rescaled_oracle_in_the_wrapper():
    """The oracle mapped into CLIP-direct's range: the calibrated bonus fires at the goal only."""
    rng = dict(oracle_start=START, oracle_goal=GOAL)
    wenv, first, last = _oracle_rollout(RewardZeroConfig(potential="oracle", tau_mode="relative",
                                                         **rng))
    assert wenv.reward_config.tau_span == pytest.approx(GOAL - START)  # the oracle's own span
    env = PointMass(physics="euler")
    progress = np.asarray(jax.vmap(env.progress)(_batched(last)))
    assert np.all(progress > 0.95)  # the oracle reached the target
    np.testing.assert_allclose(last.metrics["potential"], START + (GOAL - START) * progress,
                               rtol=1e-5, atol=1e-6)
    assert np.all(np.asarray(first.metrics["activation"]) < 0.1)
    assert np.all(np.asarray(last.metrics["activation"]) > 0.5)
    _, first_a, last_a = _oracle_rollout(RewardZeroConfig(potential="oracle", **rng))
    assert np.all(np.asarray(first_a.metrics["activation"]) < 0.002)
    assert np.all(np.asarray(last_a.metrics["activation"]) < 0.002)


def test_clip_relative_needs_a_span_or_reference():
    env = PointMass(physics="euler")
    cfg = RewardZeroConfig(resolution=16, tau_mode="relative")
    with pytest.raises(ValueError, match="set tau_span, or pass reference="):
        RewardZero.create(env, clip=FakeEmbedder(), config=cfg)


def test_measured_span_is_the_potential_rise_of_the_reference():
    env, emb = PointMass(physics="euler"), FakeEmbedder()
    states = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(1), 2))
    start = states.pipeline_state
    goal = start.replace(qpos=jnp.tile(jnp.array([0.3, 0.0]), (2, 1)))
    cfg = RewardZeroConfig(resolution=16, tau_mode="relative")
    rz = RewardZero.create(env, clip=emb, config=cfg, reference=(start, goal))
    render = jax.vmap(env.render_fn(16, 16))
    e0, eg = emb.embed_images(render(start)), emb.embed_images(render(goal))
    text = jnp.asarray(rz.text.goal)
    want = np.mean(np.asarray(clip_direct_potential(eg, text, e0, 0.7)
                              - clip_direct_potential(e0, text, e0, 0.7)))
    assert want > 0.1  # this fixture's potential rises from these starts to the target
    assert rz.config.tau_span == pytest.approx(float(want), rel=1e-5)
    with pytest.raises(ValueError, match="must be > 0"):  # a "goal" that is the start
        measure_span(rz, start, start)
    assert "tau_span=" in threshold_text(rz.config)


def test_logged_episode_stats_match_numpy():
    """Per-episode Phi mean/min/max and sigma mean, through Brax's episode logger, vs NumPy."""
    env, emb = PointMass(physics="euler"), FakeEmbedder()
    n, length, steps = 4, 3, 7
    cfg = RewardZeroConfig(resolution=16, tau=-0.2, k=10.0)  # tau inside the fixture's range
    wenv = RewardZero.create(env, clip=emb, config=cfg).wrap_for_training(
        env, episode_length=length)
    step = jax.jit(wenv.step)
    state = jax.jit(wenv.reset)(jax.random.split(jax.random.PRNGKey(0), n))
    actions = jax.random.uniform(jax.random.PRNGKey(3), (steps, n, 2), minval=-1, maxval=1)
    phi, act, ems, dones = [], [], [], []
    for t in range(steps):
        state = step(state, actions[t])
        phi.append(np.asarray(state.metrics["potential"]))
        act.append(np.asarray(state.metrics["activation"]))
        ems.append({k: np.asarray(v) for k, v in state.info["episode_metrics"].items()})
        dones.append(np.asarray(state.info["episode_done"]))
    phi, act = np.stack(phi), np.stack(act)
    assert np.ptp(act) > 0.05  # the activation varies, so the means test something
    # episodes are steps 1-3 and 4-6; the wrapper's statistics at their last step:
    want = {"potential/mean": [], "potential/min": [], "potential/max": [],
            "activation/mean": []}
    for t_end in (2, 5):
        sl = slice(t_end - length + 1, t_end + 1)
        assert np.all(dones[t_end] == 1)
        got = ems[t_end]
        for key, fn, x in (("potential/mean", np.mean, phi), ("potential/min", np.min, phi),
                           ("potential/max", np.max, phi), ("activation/mean", np.mean, act)):
            np.testing.assert_allclose(got[key], fn(x[sl], axis=0), rtol=1e-5, atol=1e-6)
            want[key].extend(fn(x[sl], axis=0).tolist())
    # Brax's training-episode logger (what ppo.train runs) averages them over finished episodes
    seen = {}
    log = brax_logger.EpisodeMetricsLogger(steps_between_logging=1,
                                           progress_fn=lambda s, m: seen.update(m))
    stacked = {k: np.stack([e[k] for e in ems], axis=1) for k in ems[0]}  # [N, T]
    log.update_episode_metrics(stacked, np.stack(dones, axis=1), {})
    for key in EPISODE_STAT_KEYS:
        assert seen[f"episode/{key}"] == pytest.approx(np.mean(want[key]), rel=1e-5, abs=1e-6)
    line = potential_text(seen)
    m, lo, hi = (np.mean(want[k]) for k in EPISODE_STAT_KEYS[:3])
    assert line == (f" phi {m:.3f} [{lo:.3f}, {hi:.3f}] "
                    f"sigma {np.mean(want['activation/mean']):.3f}")
    assert potential_text({"eval/return": 1.0}) == ""


def test_reference_states_of_push_cube_are_its_start_and_goal():
    from brax.envs.base import State

    from rzjax import tasks
    from rzjax.completion import episodes
    from rzjax.completion.episodes import reference_states

    env = tasks.make("push_cube")
    start, goal = reference_states("push_cube", env)

    def progress(data):
        one = jax.tree_util.tree_map(lambda x: x[0], data)
        return float(env.progress(State(one, jnp.zeros(1), 0.0, 0.0, {}, {})))

    assert start.qpos.shape[0] == goal.qpos.shape[0] == 1  # the paper set: one episode
    assert progress(start) < 0.05 and progress(goal) >= 0.97
    changed = tasks.make("push_cube", terminate_on_success=True)
    with pytest.raises(episodes.StaleEpisodesError):
        reference_states("push_cube", changed)
    with pytest.raises(episodes.MissingEpisodesError, match="completion-sense tasks"):
        reference_states("point_mass", PointMass())
