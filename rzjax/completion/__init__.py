"""Completion-sense benchmark (Reward-Zero §4.1): do potentials rise with task completion?

``run_benchmark(BenchConfig(), embedder)`` scores the paper's six episodes (+ seeded and
distractor variants) and returns a ``BenchResult``; ``report.write_tables`` and
``report.write_figures`` write it. The paper episodes come from the stored keyframe states
(``episodes.stored_episodes``) unless ``BenchConfig.paper_episodes == "rollout"``; the seeded
variant is always rolled out live (``rollout.collect_episodes``, cached under ``out_dir/cache``).

The modules, each importing only those listed after it:

* ``report`` -- the rows of every table, report.md, CSV/JSON and the PNG figures;
* this package -- ``BenchConfig``, ``run_benchmark``, ``BenchResult``;
* ``evaluator`` -- the methods, embeddings, potentials and metrics (per episode and summed);
* ``rollout`` -- live episodes: the in-graph oracle rollout, the frame cache, ``regenerate``;
* ``episodes`` -- what an episode is, the tasks' handles and the stored paper episodes;
* ``paper`` -- what the paper states, quoted.

The command line is ``bench/completion_sense.py``, a script on top.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import numpy as np

from rzjax import validate
from rzjax.clip.config import has_random_weights
from rzjax.completion import evaluator as ev
from rzjax.completion import paper
from rzjax.completion.episodes import Episode, TaskHandle, default_task_loader, stored_episodes
from rzjax.completion.rollout import NoSuccessError, collect_episodes
from rzjax.render.options import MAX_RESOLUTION
from rzjax.reward.config import RewardZeroConfig

__all__ = ["PAPER_SOURCES", "RULES", "BenchConfig", "BenchResult", "run_benchmark",
           "seeded_stages"]

PAPER_SOURCES = ("stored", "rollout")  # the paper episodes: shipped keyframe states, or live


def seeded_stages(n: int) -> tuple[float, ...]:
    """``n`` evenly spaced completion stages from 0 to 1 (11 -> 0, 0.1, ..., 1)."""
    if n < 2:
        raise ValueError(f"need at least 2 stages, got {n}")
    return tuple(float(round(x, 6)) for x in np.linspace(0.0, 1.0, n))


@dataclasses.dataclass(frozen=True)
class BenchConfig:
    """What to run. Defaults reproduce the paper's benchmark plus the seeded variants."""

    tasks: tuple[str, ...] = paper.TASK_ORDER
    seeds: int = 20  # seeded variant: successful episodes per task
    n_seeded_stages: int = 11
    run_seeded: bool = True
    run_distractor: bool = True
    height: int = 224
    width: int = 224
    alphas: tuple[float, ...] = (1.0, 0.9, 0.7, 0.5)
    vlmrm_alpha: float = 0.5
    n_boot: int = 2000
    latency_repeats: int = 10
    eps: float = ev.EPSILON
    first_seed: int = 0
    rollout_batch: int | None = None  # seeds per vmapped rollout; None = all needed at once
    baselines: tuple[tuple[str, str], ...] = ()  # VLM-RM baseline prompt overrides
    skip_failed_tasks: bool = False  # drop (and report) tasks whose oracle never succeeds
    max_attempts: int | None = None  # seeds tried per task; None = 2x needed (>= needed + 2)
    paper_episodes: str = "stored"  # one of PAPER_SOURCES
    tau: float = RewardZeroConfig.tau  # the completion bonus the report evaluates
    k: float = RewardZeroConfig.k

    def __post_init__(self):
        validate.check_fields(self, RULES)
        if not self.tasks:
            validate.fail(self, "tasks", "must name at least one task")
        if len(set(self.tasks)) != len(self.tasks):
            validate.fail(self, "tasks", "must name each task once")
        if self.run_seeded and self.seeds < 2:
            validate.fail(self, "seeds", "the seeded variant needs seeds >= 2")
        unused = sorted({t for t, _ in self.baselines} - set(self.tasks))
        if unused:
            validate.fail(self, "baselines", f"names tasks {unused} that are not among tasks="
                          f"{self.tasks}; give baseline prompts only for the tasks run")
        if self.paper_episodes == "stored" and self.first_seed != 0:
            validate.fail(self, "first_seed", "needs paper_episodes='rollout': the stored paper "
                          "episodes are the first successful seeds from 0")


# What every BenchConfig field allows beyond its type (rzjax.validate; tests keep it complete).
RULES = {
    "tasks": validate.each(validate.Rule("a non-empty task name", lambda v: bool(v.strip()))),
    "seeds": validate.at_least(1),
    "n_seeded_stages": validate.at_least(2),
    "height": validate.between(8, MAX_RESOLUTION),
    "width": validate.between(8, MAX_RESOLUTION),
    "alphas": validate.each(validate.between(0, 1)),
    "vlmrm_alpha": validate.between(0, 1),
    "n_boot": validate.Rule(">= 100 (a 95 % CI needs at least 100 resamples)",
                            lambda v: v >= 100),
    "latency_repeats": validate.at_least(1),
    "eps": validate.above(0),
    "first_seed": validate.at_least(0),
    "rollout_batch": validate.at_least(1),
    "baselines": validate.Rule("(task, sentence) pairs with a non-empty sentence",
                               lambda v: all(validate.is_sentence(s) for _, s in v)),
    "max_attempts": validate.at_least(1),
    "paper_episodes": validate.one_of(PAPER_SOURCES),
    "tau": validate.ANY,
    "k": validate.above(0),
}


@dataclasses.dataclass(frozen=True)
class BenchResult:
    """Everything the report writer needs."""

    config: BenchConfig
    clip_label: str
    device: str
    methods: tuple[ev.Method, ...]
    tasks: tuple[str, ...]
    paper_episodes: list[Episode]
    seeded_episodes: list[Episode]
    rejected: dict[str, list[int]]
    paper: dict[str, list[ev.EpisodeScore]]
    paper_distractor: dict[str, list[ev.EpisodeScore]]
    seeded: dict[str, list[ev.EpisodeScore]]
    seeded_distractor: dict[str, list[ev.EpisodeScore]]
    latency_s: dict[str, float]
    goals: dict[str, str]
    distractors: dict[str, str]
    baselines: dict[str, str]
    timings: dict[str, float]
    captioner_name: str | None = None
    missing_tasks: dict[str, str] = dataclasses.field(default_factory=dict)
    random_weights: bool = False  # the embedder's CLIP weights are random (clip_label says so)

    @property
    def reference(self) -> str | None:
        """Key of the highlighted (paper) method, the reference of paired deltas."""
        return next((m.key for m in self.methods if m.highlight), None)


def run_benchmark(
    config: BenchConfig,
    embedder: Any,
    *,
    out_dir: Path | None,
    loader: Callable[[str, int, int], TaskHandle] = default_task_loader,
    captioner: ev.Captioner | None = None,
    captioner_name: str | None = None,
    text_embed: Any = None,
    log: Callable[[str], None] = print,
) -> BenchResult:
    """Run the paper benchmark (+ seeded and distractor variants) and return all scores.

    Paper episodes come from the stored states unless ``config.paper_episodes == "rollout"``;
    live rollouts and their keyframes are cached under ``out_dir/cache``. ``embedder`` is an
    ``rzjax.reward.embedder.Embedder`` (e.g. ``ClipEmbedder(rzjax.clip.load(...))``).
    """
    timings: dict[str, float] = {}
    t_all = t0 = time.perf_counter()
    cache = Path(out_dir) / "cache" if out_dir is not None else None
    tasks, paper_eps, seeded_eps, rejected, goals, failed = _episodes(config, loader, cache, log)
    timings["episodes_s"] = time.perf_counter() - t0

    clip_label = str(embedder.name)
    raw_embedder, embedder = embedder, ev.CachedTextEmbedder(embedder)
    methods = ev.default_methods(config.alphas, config.vlmrm_alpha, captioner is not None)
    baselines = {t: ev.baseline_prompt(t, dict(config.baselines)) for t in tasks}
    distractors = {}
    if config.run_distractor and len(tasks) >= 2:
        # Each task gets the next present task's goal (cyclic in the paper's order): a goal
        # about different objects.
        present = [t for t in paper.TASK_ORDER if t in tasks] + sorted(
            set(tasks) - set(paper.TASK_ORDER))
        distractors = {t: goals[present[(i + 1) % len(present)]] for i, t in enumerate(present)}
    elif config.run_distractor:
        log("distractor variant skipped: it needs at least 2 tasks")

    t0 = time.perf_counter()
    # Embed every distinct episode once: live paper episodes are among the seeded ones.
    pool = list(seeded_eps)
    index = {id(e): i for i, e in enumerate(pool)}
    for e in paper_eps:
        if id(e) not in index:
            index[id(e)] = len(pool)
            pool.append(e)
    embedded = ev.embed_episodes(pool, embedder, captioner, text_embed)
    timings["embed_s"] = time.perf_counter() - t0
    # The 4-keyframe view of each paper episode and the seeded-stage view of each seeded one.
    paper_eps = [embedded[index[id(e)]].at_stages(paper.PAPER_STAGES) for e in paper_eps]
    seeded_view = []
    if config.run_seeded:
        stages = seeded_stages(config.n_seeded_stages)
        seeded_view = [e.at_stages(stages) for e in embedded[: len(seeded_eps)]]

    t0 = time.perf_counter()
    score = functools.partial(ev.score, methods=methods, embedder=embedder, baselines=baselines,
                              text_embed=text_embed, eps=config.eps)
    scores = dict(paper=score(paper_eps), paper_distractor={}, seeded={}, seeded_distractor={})
    if distractors:
        scores["paper_distractor"] = score(paper_eps, goals=distractors)
    if seeded_view:
        scores["seeded"] = score(seeded_view)
        if distractors:
            scores["seeded_distractor"] = score(seeded_view, goals=distractors)
    timings["score_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    first = paper_eps[0]
    goal_emb = np.asarray(embedder.embed_text([first.goal]))[0]
    base_emb = np.asarray(embedder.embed_text([baselines[first.task]]))[0]
    latency = {  # a latency probe must not hit the text cache: the raw embedder
        m.key: ev.measure_latency(m, raw_embedder, first.frames[-1], goal_emb, base_emb,
                                  captioner=captioner, repeats=config.latency_repeats)
        for m in methods
    }
    timings["latency_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - t_all
    dev = jax.devices()[0]
    return BenchResult(
        config=config, clip_label=clip_label, random_weights=has_random_weights(raw_embedder),
        device=f"{dev.platform}:{getattr(dev, 'device_kind', '')}", methods=methods,
        tasks=tasks, paper_episodes=paper_eps, seeded_episodes=seeded_eps, rejected=rejected,
        **scores, latency_s=latency, goals=goals, distractors=distractors, baselines=baselines,
        timings=timings, captioner_name=captioner_name, missing_tasks=failed,
    )


def _episodes(config: BenchConfig, loader: Callable[[str, int, int], TaskHandle],
              cache: Path | None, log: Callable[[str], None]):
    """(tasks, paper episodes, seeded episodes, rejected seeds, goals, failed tasks) per
    ``config``; a task whose oracle never succeeds is dropped with ``skip_failed_tasks``."""
    stored = config.paper_episodes == "stored"
    need = paper.episodes_per_task(config.tasks)
    st_seeded = seeded_stages(config.n_seeded_stages)
    # Live paper episodes share the seeded rollout: one compiled rollout per task serves both.
    live_stages = st_seeded if stored else tuple(sorted(set(paper.PAPER_STAGES) | set(st_seeded)))
    if not config.run_seeded:
        live_stages = paper.PAPER_STAGES
    paper_eps: list[Episode] = []
    seeded_eps: list[Episode] = []
    rejected: dict[str, list[int]] = {}
    goals: dict[str, str] = {}
    failed: dict[str, str] = {}
    for task in config.tasks:
        handle = loader(task, config.height, config.width)
        paper_t: list[Episode] = []
        seeded_t: list[Episode] = []
        rej: list[int] = []
        n_live = max(0 if stored else need[task], config.seeds if config.run_seeded else 0)
        try:
            if stored:
                paper_t, rej = stored_episodes(handle)
            if n_live:
                valid, rej_live = collect_episodes(
                    handle, n_live, live_stages, cache_dir=cache, hw=(config.height, config.width),
                    first_seed=config.first_seed, batch=config.rollout_batch,
                    max_attempts=config.max_attempts, log=log)
                rej = sorted(set(rej) | {e.seed for e in rej_live})
                paper_t = paper_t if stored else valid[: need[task]]
                seeded_t = valid if config.run_seeded else []
        except NoSuccessError as e:
            if not config.skip_failed_tasks:
                raise
            failed[task] = str(e)
            log(f"{task}: SKIPPED, {e}")
            continue
        paper_eps += paper_t
        seeded_eps += seeded_t
        goals[task] = handle.goal
        rejected[task] = rej
        source = "stored states" if stored else "rolled out"
        log(f"{task}: paper episodes from {source}, {n_live} rolled out, rejected seeds {rej}")
    tasks = tuple(t for t in config.tasks if t not in failed)
    if not tasks:
        raise NoSuccessError(f"no task produced successful oracle rollouts: {failed}")
    # Paper row order: drawer x2, anymal, push, peg, stack.
    order = {t: i for i, t in enumerate(paper.TASK_ORDER)}
    paper_eps.sort(key=lambda e: (order.get(e.task, len(order)), e.seed))
    return tasks, paper_eps, seeded_eps, rejected, goals, failed
