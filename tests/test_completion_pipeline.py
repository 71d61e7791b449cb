"""Keyframe selection, caching and the report pipeline on a tiny synthetic env (fast, no MJX).

The env is a point moving along x by a fixed step per control step; progress = clip(x, 0, 1).
Its renderer paints a bar whose length is x, and the embedder is a fixed random projection of
pooled pixels, so potentials are deterministic and known to track x.
"""

import json
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import State

from rzjax.completion import BenchConfig, run_benchmark
from rzjax.completion.episodes import TaskHandle
from rzjax.completion.report import FILES, write_figures, write_tables
from rzjax.completion.rollout import NoSuccessError, collect_episodes, make_rollout


class LineEnv:
    """x_{t+1} = x_t + step (capped at ``cap``); success once x >= 1."""

    def __init__(self, step=0.0625, cap=2.0, name="line", goal="The bar is full", success_at=1.0):
        self.step_size, self.cap, self.name, self.goal, self.camera = step, cap, name, goal, "fake"
        self.success_at = success_at

    def reset(self, rng):
        x = jax.random.uniform(rng, (), maxval=1e-3) * 0.0  # seed-independent start
        m = {"success": jnp.float32(0), "nan": jnp.float32(0)}
        return State({"x": x}, jnp.zeros(1), jnp.float32(0), jnp.float32(0), m)

    def step(self, state, action):
        x = jnp.minimum(state.pipeline_state["x"] + action[0], self.cap)
        m = dict(state.metrics, success=(x >= self.success_at).astype(jnp.float32))
        return state.replace(pipeline_state={"x": x}, metrics=m)

    def progress(self, state):
        return jnp.clip(state.pipeline_state["x"], 0.0, 1.0)

    def render(self, data, h=32, w=32):
        cols = jnp.arange(w) < jnp.round(jnp.clip(data["x"], 0, 1) * w)
        img = jnp.where(cols[None, :, None], jnp.array([200, 30, 30]), jnp.array([20, 20, 20]))
        return jnp.broadcast_to(img, (h, w, 3)).astype(jnp.uint8)


def oracle(env):
    return SimpleNamespace(
        init=lambda s: jnp.int32(0),
        act=lambda o, s: (jnp.full((1,), env.step_size), o + 1),
    )


def handle(env, n_steps=24):
    return TaskHandle(
        env.name, env, oracle(env), env.render, env.goal, "fake", n_steps, repr(vars(env))
    )


class FakeEmbedder:
    name = "fake-embedder (test)"
    image_size = 32

    def __init__(self):
        self.proj = jax.random.normal(jax.random.PRNGKey(0), (3, 8))

    def embed_images(self, frames):
        e = jnp.mean(frames.astype(jnp.float32) / 255.0, axis=(1, 2)) @ self.proj
        return e / jnp.linalg.norm(e, axis=-1, keepdims=True)

    def embed_text(self, sentences):
        out = []
        for s in sentences:
            v = np.random.default_rng(sum(map(ord, s))).normal(size=8)
            out.append(v / np.linalg.norm(v))
        return np.asarray(out, np.float32)


def test_keyframe_rules_hand_worked():
    env = LineEnv()  # progress after t steps = t / 16 (exact in binary)
    run = jax.jit(make_rollout(env, oracle(env), (0.0, 0.33, 0.66, 1.0), 24))
    r = run(jax.random.PRNGKey(0))
    # first t with t/16 >= 0.33 is 6 (0.375); >= 0.66 is 11 (0.6875); success at 16
    assert r.keyframe_step.tolist() == [0, 6, 11, 16]
    np.testing.assert_allclose(r.keyframe_progress, [0, 0.375, 0.6875, 1.0])
    np.testing.assert_allclose(np.asarray(r.keyframe_data["x"]), [0, 0.375, 0.6875, 1.0])
    assert bool(r.success) and int(r.success_step) == 16 and bool(r.reached.all())
    assert r.progress.shape == (25,) and float(r.progress[3]) == pytest.approx(3 / 16)


def test_unsuccessful_rollout_falls_back_to_max_progress():
    env = LineEnv(step=0.1, cap=0.5)
    r = jax.jit(make_rollout(env, oracle(env), (0.0, 0.33, 0.66, 1.0), 10))(jax.random.PRNGKey(1))
    assert not bool(r.success) and int(r.success_step) == -1
    assert r.reached.tolist() == [True, True, False, False]
    assert int(r.keyframe_step[-1]) == 5 and float(r.keyframe_progress[-1]) == pytest.approx(0.5)


def test_end_frame_needs_full_progress_not_just_success():
    # success region starts at progress 0.5 (like PushCube); 100 % = success and progress >= 0.97
    env = LineEnv(success_at=0.5)
    r = jax.jit(make_rollout(env, oracle(env), (0.0, 0.5, 1.0), 24))(jax.random.PRNGKey(0))
    assert r.keyframe_step.tolist() == [0, 8, 16] and int(r.success_step) == 8
    # never reaching 0.97: the successful frame of maximum progress (first of equals)
    env = LineEnv(step=0.1, cap=0.8, success_at=0.5)
    r = jax.jit(make_rollout(env, oracle(env), (0.0, 0.5, 1.0), 12))(jax.random.PRNGKey(0))
    assert bool(r.success) and r.reached.tolist() == [True, True, False]
    assert int(r.keyframe_step[-1]) == 8 and float(r.keyframe_progress[-1]) == pytest.approx(0.8)


def test_bad_stages_raise():
    env = LineEnv()
    for bad in [(0.0, 0.5), (0.33, 1.0), (0.0, 0.7, 0.5, 1.0)]:
        with pytest.raises(ValueError, match="stages"):
            make_rollout(env, oracle(env), bad, 4)


def test_collect_caches_and_rejects(tmp_path):
    logs = []
    h = handle(LineEnv())
    valid, rej = collect_episodes(h, 3, (0, 0.5, 1), cache_dir=tmp_path, log=logs.append, batch=2)
    assert [e.seed for e in valid] == [0, 1, 2] and not rej and len(logs) == 2
    assert valid[0].frames.shape == (3, 32, 32, 3) and valid[0].frames.dtype == np.uint8
    logs.clear()
    again, _ = collect_episodes(h, 3, (0, 0.5, 1), cache_dir=tmp_path, log=logs.append, batch=2)
    assert not logs  # served from the .npz cache
    np.testing.assert_array_equal(again[2].frames, valid[2].frames)
    with pytest.raises(NoSuccessError, match="succeeded"):
        collect_episodes(
            handle(LineEnv(step=0.1, cap=0.5), 10),
            2,
            (0, 1),
            cache_dir=None,
            max_attempts=3,
            log=logs.append,
        )


def test_pipeline_writes_tables_and_figures(tmp_path):
    envs = {
        "push_cube": LineEnv(name="push_cube", goal="The cube is at the target position"),
        "stack_cube": LineEnv(step=0.05, name="stack_cube", goal="The red cube is stacked"),
    }
    cfg = BenchConfig(
        tasks=("push_cube", "stack_cube"),
        seeds=3,
        n_boot=200,
        latency_repeats=2,
        paper_episodes="rollout",
    )
    res = run_benchmark(
        cfg,
        FakeEmbedder(),
        out_dir=tmp_path,
        loader=lambda n, h, w: handle(envs[n], 30),
        log=lambda s: None,
    )
    assert [e.task for e in res.paper_episodes] == ["push_cube", "stack_cube"]
    assert res.distractors == {
        "push_cube": envs["stack_cube"].goal,
        "stack_cube": envs["push_cube"].goal,
    }
    for e in res.paper_episodes:
        np.testing.assert_allclose(e.progress, [0, 0.33, 0.66, 1.0], atol=0.05)
    assert len(res.seeded["clip_direct_a0.7"]) == 6
    assert all(len(s.stages) == 11 for s in res.seeded["clip_direct_a0.7"])
    # wiring: at the first frame cos(s, s0) = 1, so Phi_0 = alpha * cos(s0, goal) - (1 - alpha)
    emb = FakeEmbedder()
    e0 = np.asarray(emb.embed_images(jnp.asarray(res.paper_episodes[0].frames[:1])))[0]
    g = emb.embed_text([envs["push_cube"].goal])[0]
    phi0 = res.paper["clip_direct_a0.7"][0].potentials[0]
    assert phi0 == pytest.approx(0.7 * float(e0 @ g) - 0.3, abs=1e-5)
    assert res.paper["clip_direct_a1"][0].potentials[0] == pytest.approx(float(e0 @ g), abs=1e-5)
    # links planted under every report file's name are replaced, their targets left alone
    outside = tmp_path / "outside"
    outside.mkdir()
    names = [*FILES.values(), "keyframes.png", "potential_vs_completion.png",
             "seeded_potentials.png"]
    for name in names:
        (outside / name).write_text("precious")
        (tmp_path / name).symlink_to(outside / name)
    paths = {**write_tables(res, tmp_path), **write_figures(res, tmp_path)}
    assert {"keyframes", "potentials", "seeded"} <= set(paths)  # seeded runs: their figure
    for p in paths.values():
        assert p.is_file() and not p.is_symlink() and p.stat().st_size > 0
    assert all((outside / n).read_text() == "precious" for n in names)
    md = paths["md"].read_text()
    assert "quoted (paper Tab. 2" in md and "measured (rzjax MJX frames; fake-embedder" in md
    assert "not run: no captioner configured" in md and "Seeded distractor" in md
    csv = paths["table"].read_text().splitlines()
    assert csv[0].startswith("variant,method,label,source,clip")
    assert sum(",quoted," in line for line in csv) == 4
    # the completion bonus at the keyframes: sigma recomputed here, one line per task
    assert "### Completion bonus at the keyframes (clip_direct_a0.7)" in md
    bonus = json.loads(paths["json"].read_text())["completion_bonus"]
    assert [r["task"] for r in bonus] == ["push_cube", "stack_cube"]
    for r in bonus:
        score = next(s for s in res.paper["clip_direct_a0.7"] if s.task == r["task"])
        phi = np.asarray(score.potentials, np.float64)
        sig = 1.0 / (1.0 + np.exp(-cfg.k * (phi - cfg.tau)))
        np.testing.assert_allclose(r["episodes"][0]["sigma_absolute"], sig, rtol=1e-4, atol=1e-7)
        assert r["inert"] == (sig[-1] < 0.01)
        word = "**inert**" if r["inert"] else "fires"
        assert f"- {r['task']}: the bonus {word} at the 100 % frame" in md
        span = phi[-1] - phi[0]
        if span > 0:
            assert r["tau_span"] == pytest.approx(span, rel=1e-6)
            rel = 1.0 / (1.0 + np.exp(-cfg.k * ((phi - phi[0]) / span - cfg.tau)))
            np.testing.assert_allclose(r["episodes"][0]["sigma_relative"], rel, rtol=1e-4)
        else:
            assert r["tau_span"] is None and "No relative τ" in md


def test_caption_method_is_pluggable(tmp_path):
    env = LineEnv(name="push_cube", goal="The cube is at the target position")
    words = ["empty", "quarter", "half", "most", "full"]

    def captioner(frames):
        fill = (frames[:, 0, :, 0] > 100).mean(axis=1)
        return [f"the bar is {words[int(round(f * 4))]}" for f in fill]

    cfg = BenchConfig(
        tasks=("push_cube",),
        seeds=2,
        run_distractor=False,
        n_boot=200,
        latency_repeats=1,
        paper_episodes="rollout",
    )
    res = run_benchmark(
        cfg,
        FakeEmbedder(),
        out_dir=None,
        loader=lambda n, h, w: handle(env),
        captioner=captioner,
        log=lambda s: None,
    )
    assert "caption" in res.paper and res.latency_s["caption"] > 0
    assert len(res.paper["caption"][0].potentials) == 4


def test_cache_key_follows_task_and_oracle_code():
    """Cached episodes must be re-rolled when the task or oracle code changes."""
    from rzjax.completion.episodes import code_digest
    from rzjax.tasks import open_drawer, open_drawer_oracle, push_cube

    a = code_digest(*open_drawer.OpenDrawer.__mro__, open_drawer_oracle.oracle)
    assert a == code_digest(open_drawer_oracle.oracle, *open_drawer.OpenDrawer.__mro__)  # stable
    assert a != code_digest(*open_drawer.OpenDrawer.__mro__)  # the oracle's source counts
    assert a != code_digest(*push_cube.PushCube.__mro__, open_drawer_oracle.oracle)


def test_random_weights_say_so_in_the_report():
    """An embedder holding the random-weight fixture is reported as such: the text cache the
    benchmark wraps around the embedder must not hide its config."""
    from rzjax.clip.config import RANDOM_FIXTURE, model
    from rzjax.completion.report import markdown_report

    env = LineEnv(name="push_cube", goal="The cube is at the target position")
    cfg = BenchConfig(tasks=("push_cube",), run_seeded=False, run_distractor=False, n_boot=100,
                      latency_repeats=1, paper_episodes="rollout")
    fixture = FakeEmbedder()
    fixture.config = model(RANDOM_FIXTURE).config
    for embedder, random in ((fixture, True), (FakeEmbedder(), False)):
        res = run_benchmark(cfg, embedder, out_dir=None, loader=lambda n, h, w: handle(env),
                            log=lambda s: None)
        assert res.random_weights == random
        assert ("these numbers say nothing about CLIP" in markdown_report(res)) == random
