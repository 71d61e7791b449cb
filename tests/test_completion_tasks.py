"""The benchmark on the real MJX tasks with the tiny random-weight CLIP (CPU).

The paper episodes come from the stored keyframe states (rzjax/assets/completion/), so the
module-scoped run only renders them (no physics). Separate checks tie the stored states to the
tasks as they are now: their progress (CPU MuJoCo forward + the task's ``progress``) must match
what was stored and the nominal stages, and one episode is rolled out again in MJX and must
follow the stored one (the only test here that compiles MJX physics).
"""


import jax
import mujoco
import numpy as np
import pytest
from brax.envs.base import State
from mujoco import mjx

from rzjax.completion import BenchConfig, paper, run_benchmark
from rzjax.completion import episodes as store
from rzjax.completion.episodes import (
    default_task_loader,
    paper_fingerprint,
    stored_episodes,
    task_fingerprint,
)
from rzjax.completion.paper import TASK_ORDER
from rzjax.completion.report import write_figures, write_tables

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def handles():
    return {t: default_task_loader(t) for t in TASK_ORDER}


@pytest.fixture(scope="module")
def bench(handles, tmp_path_factory):
    from rzjax import clip as rzclip
    from rzjax.reward.embedder import ClipEmbedder

    out = tmp_path_factory.mktemp("completion_sense")
    lines = []
    cfg = BenchConfig(tasks=tuple(handles), run_seeded=False, n_boot=200, latency_repeats=2)
    res = run_benchmark(
        cfg,
        ClipEmbedder(rzclip.tiny_random(0)),
        out_dir=out,
        loader=lambda n, h, w: handles[n],
        log=lambda line: (print(line), lines.append(line)),
    )
    paths = {**write_tables(res, out), **write_figures(res, out)}
    return res, paths, lines


def test_pipeline_writes_table_and_figures(bench):
    res, paths, lines = bench
    print(f"completion-sense pipeline on {res.tasks}: timings {res.timings}")
    for key in ("md", "table", "seeded", "episodes", "json", "keyframes", "potentials"):
        assert paths[key].is_file() and paths[key].stat().st_size > 0, key
    md = paths["md"].read_text()
    assert "tiny-random (RANDOM WEIGHTS, test fixture, not CLIP)" in md
    assert res.random_weights and "these numbers say nothing about CLIP" in md
    assert "quoted (paper Tab. 2" in md and "13/18" in md
    # paper set: drawer x2, anymal, push, peg, stack (6 episodes, 18 transitions)
    expected = [t for t in TASK_ORDER for _ in range(2 if t == "open_drawer" else 1)]
    assert [e.task for e in res.paper_episodes] == expected
    n_tr = sum(s.metrics.n_transitions for s in res.paper["clip_direct_a0.7"])
    assert n_tr == 18 and "18 forward transitions" in md
    assert not res.missing_tasks and not res.seeded
    for line in paths["table"].read_text().splitlines()[1:]:
        assert ("quoted" in line) != ("RANDOM WEIGHTS" in line), line  # never labelled CLIP
    # The paper episodes are rendered from stored states, never rolled out again.
    for task in res.tasks:
        assert f"{task}: paper episodes from stored states, 0 rolled out" in "\n".join(lines), task


def test_keyframe_progress_near_nominal_stages(bench):
    res, _, _ = bench
    for e in res.paper_episodes:
        assert e.success and e.valid, (e.task, e.seed)
        assert e.frames.shape == (4, 224, 224, 3) and e.frames.dtype == np.uint8
        # 0 % is the reset frame by definition (stack_cube's progress there is ~0.11: its reach
        # term is already partly satisfied); 33/66/100 % must be within 3 points.
        assert e.steps[0] == 0
        err = np.abs(e.progress[1:] - np.asarray([0.33, 0.66, 1.0]))
        assert err.max() <= 0.03, (e.task, e.seed, e.progress.tolist(), e.steps.tolist())
        assert np.all(np.diff(e.steps) >= 0), (e.task, e.steps.tolist())
        assert e.frames[0].std() > 0 and not np.array_equal(e.frames[0], e.frames[-1])
    a, b = [e for e in res.paper_episodes if e.task == "open_drawer"]
    assert a.seed != b.seed and not np.array_equal(a.frames[0], b.frames[0])  # two configurations


def test_paper_distractor_variant(bench):
    res, _, _ = bench
    goals = {s.task: s.goal for s in res.paper_distractor["clip_direct_a0.7"]}
    assert set(goals) == set(res.tasks) and all(goals[t] != res.goals[t] for t in res.tasks)
    assert len(res.paper_distractor["vlmrm_a0.5"]) == 6


def test_changed_task_is_refused(handles):
    """Another config or model gives another fingerprint, and the stored states are refused."""
    import dataclasses

    import rzjax.tasks as tasks

    h = handles["push_cube"]
    assert task_fingerprint("push_cube", tasks.make("push_cube")) == h.fingerprint
    changed = task_fingerprint("push_cube", tasks.make("push_cube", sim_dt=0.0025))
    assert changed != h.fingerprint
    with pytest.raises(store.StaleEpisodesError, match=r"'push_cube'.*--regenerate"):
        stored_episodes(dataclasses.replace(h, fingerprint=changed))


def _forwarded(handle, states, k):
    """mjx.Data of keyframe ``k`` rebuilt from its physical state by CPU MuJoCo's mj_forward."""
    m = handle.env.mj_model
    d = mujoco.MjData(m)
    for field in store.STATE_FIELDS:
        if np.ndim(states[field][k]) == 0:  # time
            setattr(d, field, float(states[field][k]))
        else:
            getattr(d, field)[...] = states[field][k]
    mujoco.mj_forward(m, d)
    return mjx.put_data(m, d)


@pytest.mark.parametrize("task", TASK_ORDER)
def test_stored_states_match_the_task(handles, task):
    """The task's own progress of each stored state matches the stored progress and stage."""
    h = handles[task]
    entry = store.read_store(store.default_store_path(), task, paper_fingerprint(h))
    progress = jax.jit(h.env.progress)
    for ep in entry["episodes"]:
        states = ep["states"]
        for k, nominal in enumerate(paper.PAPER_STAGES):
            data = _forwarded(h, states, k)
            # progress reads pipeline_state; anymal_reach's falls back from info to |goal xy|.
            p = float(progress(State(data, np.zeros(1), 0.0, 0.0, {}, {})))
            # Stored poses lag qpos by one physics substep (see POSE_FIELDS): a few points.
            assert abs(p - float(ep["progress"][k])) <= 0.03, (task, int(ep["seed"]), k, p)
            if k:
                assert abs(p - nominal) <= 0.05, (task, int(ep["seed"]), k, p)
            # The stored poses are this keyframe's (one substep behind qpos): nearer than any
            # other keyframe's, and exact at the reset frame.
            gap = np.abs(np.asarray(data.geom_xpos)[None] - states["geom_xpos"]).max(axis=(1, 2))
            assert int(np.argmin(gap)) == k and (k > 0 or gap[0] < 1e-5), (task, k, gap)


def test_stored_episode_is_what_a_rollout_gives_now(handles, bench):
    """Roll push_cube seed 0 out again in MJX up to its 100 % keyframe (a control step): the
    approach, the step where the cube first moves and the pushed distance match the stored ones.
    This catches a change of the oracle, the dynamics or the reset that the model/config
    fingerprint cannot see; a plain scan of the task's step (no keyframe bookkeeping) keeps the
    compile to one MJX step.

    Unbatched (the stored rollout was vmapped; a vmapped MJX step compiles twice as long), and
    pushing is a chaotic contact: after the first contact, float noise of another CPU grows to
    14 progress points and 2.9 cm within 15 steps (0.010 / 2.2 mm on the CPU that stored it). So
    the trace is compared tightly up to a few steps past the first contact, and after it only
    physically: the cube gets most of the way, and every body ends within 4 cm.
    """
    h = handles["push_cube"]
    (old,) = [e for e in bench[0].paper_episodes if e.task == "push_cube"]
    n = int(old.steps[-1])
    assert n == old.steps[-1], old.steps  # the 100 % keyframe of push_cube is a control step

    @jax.jit
    def rollout(rng):
        state = h.env.reset(rng)

        def body(carry, _):
            state, ostate = carry
            action, ostate = h.oracle.act(ostate, state)
            state = h.env.step(state, action)
            return (state, ostate), h.env.progress(state)

        (state, _), trace = jax.lax.scan(body, (state, h.oracle.init(state)), None, length=n)
        return state.pipeline_state.xpos, trace

    xpos, trace = rollout(jax.random.PRNGKey(old.seed))
    print("max |d progress|", np.abs(trace - old.trace[1 : n + 1]).max())
    print("max |d body xpos|", np.abs(xpos - old.states["xpos"][-1]).max())
    trace, stored = np.asarray(trace), old.trace[1 : n + 1]
    onset, stored_onset = int(np.argmax(trace > 0.03)), int(np.argmax(stored > 0.03))
    assert stored_onset > 0 and abs(onset - stored_onset) <= 2, (onset, stored_onset)
    np.testing.assert_allclose(trace[: stored_onset + 4], stored[: stored_onset + 4], atol=0.06)
    assert trace.max() >= 0.8 * stored.max(), (trace.max(), stored.max())
    np.testing.assert_allclose(np.asarray(xpos), old.states["xpos"][-1], atol=0.04)
