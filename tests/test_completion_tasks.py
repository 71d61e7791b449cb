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
    cfg = BenchConfig(tasks=tuple(handles), seeds=2, n_boot=200, latency_repeats=2)
    res = run_benchmark(
        cfg, ClipEmbedder(rzclip.tiny_random(0)), out_dir=out,
        loader=lambda n, h, w: handles[n], log=print,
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
    # 6 paper episodes: drawer x2, anymal, push, peg, stack -> 18 transitions
    assert [e.task for e in res.paper_episodes] == [
        "open_drawer", "open_drawer", "anymal_reach", "push_cube", "peg_insertion", "stack_cube"
    ]
    assert sum(s.metrics.n_transitions for s in res.paper["clip_direct_a0.7"]) == 18
    assert "| 18 forward transitions" not in md and "18 forward transitions" in md
    for line in paths["table"].read_text().splitlines()[1:]:
        assert ("quoted" in line) != ("RANDOM WEIGHTS" in line), line  # never labelled CLIP


def test_keyframe_progress_near_nominal_stages(bench):
    res, _, _ = bench
    for e in res.paper_episodes:
        assert e.success and e.valid, (e.task, e.seed)
        err = np.abs(e.progress - np.asarray([0.0, 0.33, 0.66, 1.0]))
        assert err.max() <= 0.03, (e.task, e.seed, e.progress.tolist(), e.steps.tolist())
        assert np.all(np.diff(e.steps) >= 0), (e.task, e.steps.tolist())
    a, b = [e for e in res.paper_episodes if e.task == "open_drawer"]
    assert a.seed != b.seed and not np.array_equal(a.frames[0], b.frames[0])


def test_seeded_and_distractor_variants(bench):
    res, _, _ = bench
    n_tasks = len(res.tasks)
    for key in ("clip_direct_a0.7", "vlmrm_a0.5"):
        assert len(res.seeded[key]) == 2 * n_tasks
        assert all(len(s.stages) == 11 for s in res.seeded[key])
        assert len(res.seeded_distractor[key]) == 2 * n_tasks
    goals = {s.task: s.goal for s in res.seeded_distractor["clip_direct_a0.7"]}
    assert all(goals[t] != res.goals[t] for t in res.tasks)
