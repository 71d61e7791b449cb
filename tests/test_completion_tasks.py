"""The benchmark end to end on the real MJX tasks with the tiny random-weight CLIP (CPU).

One module-scoped run (every registered task, 2 seeds, so the paper set, the 11-stage seeded
variant and the distractor variant all come from one vmapped rollout per task) feeds all tests.
"""

import time

import numpy as np
import pytest

from rzjax.completion.episodes import default_task_loader
from rzjax.completion.figures import write_figures
from rzjax.completion.runner import BenchConfig, run_benchmark
from rzjax.completion.score import TASK_ORDER
from rzjax.completion.tables import write_tables

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    from rzjax import clip as rzclip
    from rzjax.reward.embedder import ClipEmbedder

    out = tmp_path_factory.mktemp("completion_sense")
    t0 = time.perf_counter()
    handles = {t: default_task_loader(t) for t in TASK_ORDER}
    # A task whose oracle stops succeeding is dropped and listed in res.missing_tasks, so the
    # other tests still run; test_every_paper_task_succeeds below then fails and names it.
    cfg = BenchConfig(
        tasks=tuple(handles), seeds=2, n_boot=200, latency_repeats=2, skip_failed_tasks=True
    )
    res = run_benchmark(
        cfg,
        ClipEmbedder(rzclip.tiny_random(0)),
        out_dir=out,
        loader=lambda n, h, w: handles[n],
        log=print,
    )
    paths = {**write_tables(res, out), **write_figures(res, out)}
    return res, paths, time.perf_counter() - t0


def test_pipeline_writes_table_and_figures(bench):
    res, paths, elapsed = bench
    print(f"completion-sense pipeline on {res.tasks}: {elapsed:.1f}s, timings {res.timings}")
    for key in ("md", "table", "seeded", "episodes", "json", "keyframes", "potentials", "seeded"):
        assert paths[key].is_file() and paths[key].stat().st_size > 0, key
    md = paths["md"].read_text()
    assert "tiny-random (RANDOM WEIGHTS, test fixture, not CLIP)" in md
    assert "quoted (paper Tab. 2" in md and "13/18" in md
    # paper set: drawer x2, anymal, push, peg, stack (6 episodes, 18 transitions) when all succeed
    expected = [t for t in TASK_ORDER for _ in range(2 if t == "open_drawer" else 1)]
    expected = [t for t in expected if t in res.tasks]
    assert [e.task for e in res.paper_episodes] == expected
    n_tr = sum(s.metrics.n_transitions for s in res.paper["clip_direct_a0.7"])
    assert n_tr == 3 * len(expected) and f"{n_tr} forward transitions" in md
    # Everything but the (cached, compile-bound) MJX rollouts: embed, score, time, write.
    assert elapsed - res.timings["episodes_s"] < 120, (elapsed, res.timings)
    for line in paths["table"].read_text().splitlines()[1:]:
        assert ("quoted" in line) != ("RANDOM WEIGHTS" in line), line  # never labelled CLIP


def test_keyframe_progress_near_nominal_stages(bench):
    res, _, _ = bench
    for e in res.paper_episodes:
        assert e.success and e.valid, (e.task, e.seed)
        # 0 % is the reset frame by definition (stack_cube's progress there is ~0.11: its reach
        # term is already partly satisfied); 33/66/100 % must be within 3 points.
        assert e.steps[0] == 0
        err = np.abs(e.progress[1:] - np.asarray([0.33, 0.66, 1.0]))
        assert err.max() <= 0.03, (e.task, e.seed, e.progress.tolist(), e.steps.tolist())
        assert np.all(np.diff(e.steps) >= 0), (e.task, e.steps.tolist())
    drawers = [e for e in res.paper_episodes if e.task == "open_drawer"]
    if drawers:  # two different initial configurations
        a, b = drawers
        assert a.seed != b.seed and not np.array_equal(a.frames[0], b.frames[0])


def test_every_paper_task_succeeds(bench):
    res, _, _ = bench
    assert not res.missing_tasks, res.missing_tasks


def test_seeded_and_distractor_variants(bench):
    res, _, _ = bench
    n_tasks = len(res.tasks)
    for key in ("clip_direct_a0.7", "vlmrm_a0.5"):
        assert len(res.seeded[key]) == 2 * n_tasks
        assert all(len(s.stages) == 11 for s in res.seeded[key])
        assert len(res.seeded_distractor[key]) == 2 * n_tasks
    goals = {s.task: s.goal for s in res.seeded_distractor["clip_direct_a0.7"]}
    assert all(goals[t] != res.goals[t] for t in res.tasks)
