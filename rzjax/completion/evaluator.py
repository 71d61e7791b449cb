"""The potentials the benchmark compares and their scores on embedded keyframes.

The potential formulas live in ``rzjax.reward.potentials`` (the ones training uses); this
module decides which frames, sentences and prompts feed them (``Method``), embeds each keyframe
once (``embed_episodes``), scores every (method, episode) pair for any goal assignment
(``score``; the per-episode metrics are ``metrics.episode_metrics``) and times one frame's
potential (``measure_latency``).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np

from rzjax.completion.metrics import EPSILON, EpisodeMetrics, episode_metrics
from rzjax.completion.paper import TASK_ORDER
from rzjax.reward import potentials as pot

if TYPE_CHECKING:  # type hints only: episodes sit in the layer below the benchmark, beside this
    from rzjax.completion.episodes import Episode

__all__ = [
    "BASELINE_PROMPTS",
    "GENERIC_BASELINE",
    "CachedTextEmbedder",
    "Captioner",
    "EmbeddedEpisodes",
    "EpisodeScore",
    "Method",
    "baseline_prompt",
    "default_methods",
    "distractor_goals",
    "embed_all_frames",
    "embed_episodes",
    "episode_potentials",
    "measure_latency",
    "score",
    "subset",
]

# Captioner: uint8[N, H, W, 3] frames -> N scene descriptions (e.g. a VLM); host callable.
Captioner = Callable[[np.ndarray], list[str]]

# VLM-RM baseline prompts: the scene's subject *without* the goal relation, following VLM-RM's
# "a humanoid robot" baseline for "a humanoid robot kneeling". The goal-baseline direction is
# then the goal relation itself.
BASELINE_PROMPTS: dict[str, str] = {
    "open_drawer": "A cabinet with a drawer",
    "anymal_reach": "A quadruped robot",
    "push_cube": "A cube on a table",
    "peg_insertion": "A peg and a box with a hole",
    "stack_cube": "A red cube and a green cube",
}
GENERIC_BASELINE = "A robot in a simulated scene"

KINDS = ("clip_direct", "vlmrm", "caption")


@dataclasses.dataclass(frozen=True)
class Method:
    """One potential under test."""

    key: str  # short id used in CSV columns and file names
    label: str  # human-readable row label
    kind: str  # "clip_direct" | "vlmrm" | "caption"
    alpha: float = 0.7  # CLIP-direct goal weight, or VLM-RM projection strength
    highlight: bool = False  # the paper's configuration

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"Method {self.key!r}: kind={self.kind!r}, valid: {KINDS}")
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"Method {self.key!r}: alpha={self.alpha} must be in [0, 1]")


def default_methods(
    alphas: Sequence[float] = (1.0, 0.9, 0.7, 0.5),
    vlmrm_alpha: float = 0.5,
    with_caption: bool = False,
) -> tuple[Method, ...]:
    """CLIP-direct for each alpha (0.7 highlighted), VLM-RM, and the caption potential if asked."""
    out = [
        Method(
            key=f"clip_direct_a{a:g}",
            label=(
                f"CLIP-direct, alpha={a:g}"
                + (" (no baseline penalty)" if a == 1.0 else ", with baseline penalty")
            ),
            kind="clip_direct",
            alpha=float(a),
            highlight=abs(a - 0.7) < 1e-9,
        )
        for a in alphas
    ]
    out.append(
        Method(
            key=f"vlmrm_a{vlmrm_alpha:g}",
            label=f"VLM-RM goal-baseline projection, alpha={vlmrm_alpha:g}",
            kind="vlmrm",
            alpha=float(vlmrm_alpha),
        )
    )
    if with_caption:
        out.append(Method(key="caption", label="Caption -> text-embedding cosine", kind="caption"))
    return tuple(out)


def baseline_prompt(task: str, overrides: dict[str, str] | None = None) -> str:
    """The VLM-RM baseline prompt for ``task`` (override, table above, or the generic one)."""
    if overrides and task in overrides:
        return overrides[task]
    return BASELINE_PROMPTS.get(task, GENERIC_BASELINE)


def embed_all_frames(embedder: Any, frames: np.ndarray, chunk: int = 32) -> np.ndarray:
    """Embed uint8[N, H, W, 3] frames in jit-compiled chunks -> float32[N, D]."""
    fn = jax.jit(embedder.embed_images)
    out = []
    for i in range(0, frames.shape[0], chunk):
        part = frames[i : i + chunk]
        pad = chunk - part.shape[0] if frames.shape[0] > chunk else 0
        if pad:  # keep one compiled shape
            part = np.concatenate([part, np.repeat(part[-1:], pad, axis=0)])
        out.append(np.asarray(fn(jnp.asarray(part)))[: chunk - pad])
    return np.concatenate(out).astype(np.float32)


def episode_potentials(
    method: Method,
    image_emb: np.ndarray,
    goal_emb: np.ndarray,
    baseline_emb: np.ndarray | None = None,
    caption_emb: np.ndarray | None = None,
) -> np.ndarray:
    """Potentials of one episode's keyframes ``image_emb`` [K, D] (row 0 = the episode start)."""
    if method.kind == "clip_direct":
        phi = pot.clip_direct_potential(image_emb, goal_emb, image_emb[0], method.alpha)
    elif method.kind == "vlmrm":
        if baseline_emb is None:
            raise ValueError(f"{method.key}: VLM-RM needs a baseline prompt embedding")
        phi = pot.vlmrm_potential(image_emb, goal_emb, baseline_emb, method.alpha)
    else:
        if caption_emb is None:
            raise ValueError(f"{method.key}: the caption potential needs caption embeddings")
        phi = pot.caption_potential(caption_emb, goal_emb)
    return np.asarray(phi, np.float64)


class CachedTextEmbedder:
    """``embedder`` whose ``embed_text`` embeds each sentence once per run.

    The paper, distractor and seeded scores and the latency probe all ask for the same few
    sentences; every call with a new batch size would compile the text tower again.
    """

    def __init__(self, embedder: Any):
        self._embedder = embedder
        self._cache: dict[str, np.ndarray] = {}
        self.name = embedder.name

    def embed_images(self, frames):
        """The wrapped embedder's image embeddings."""
        return self._embedder.embed_images(frames)

    def embed_text(self, sentences: Sequence[str]) -> np.ndarray:
        """float32[N, D]; sentences not seen yet are embedded together in one call."""
        new = sorted(set(sentences) - set(self._cache))
        if new:
            self._cache.update(zip(new, np.asarray(self._embedder.embed_text(new)), strict=True))
        return np.stack([self._cache[s] for s in sentences]).astype(np.float32)


@dataclasses.dataclass(frozen=True)
class EpisodeScore:
    """One method on one episode."""

    task: str
    seed: int
    method: str
    goal: str
    stages: np.ndarray
    progress: np.ndarray
    potentials: np.ndarray
    metrics: EpisodeMetrics


@dataclasses.dataclass(frozen=True)
class EmbeddedEpisodes:
    """Episodes with their frame embeddings (and captions, when a captioner is configured)."""

    episodes: tuple[Episode, ...]
    image_emb: tuple[np.ndarray, ...]  # per episode float32[K, D]
    caption_emb: tuple[np.ndarray, ...] | None


def embed_episodes(
    episodes: Sequence[Episode],
    embedder: Any,
    captioner: Captioner | None = None,
    text_embed: Any = None,
) -> EmbeddedEpisodes:
    """Embed every keyframe once (and caption + text-embed it if a captioner is given)."""
    if not episodes:
        raise ValueError("embed_episodes() got no episodes")
    frames = np.concatenate([e.frames for e in episodes])
    emb = embed_all_frames(embedder, frames)
    caps_emb = None
    if captioner is not None:
        captions = list(captioner(frames))
        if len(captions) != frames.shape[0]:
            raise ValueError(
                f"captioner returned {len(captions)} captions for {len(frames)} frames"
            )
        embed_text = text_embed if text_embed is not None else embedder.embed_text
        caps_emb = np.asarray(embed_text(captions), np.float32)
    splits = np.cumsum([e.frames.shape[0] for e in episodes])[:-1]
    return EmbeddedEpisodes(
        episodes=tuple(episodes),
        image_emb=tuple(np.split(emb, splits)),
        caption_emb=tuple(np.split(caps_emb, splits)) if caps_emb is not None else None,
    )


def subset(
    embedded: EmbeddedEpisodes, stages: Sequence[float], which: Sequence[int] | None = None
) -> EmbeddedEpisodes:
    """Episodes ``which`` (default all) restricted to ``stages``, embeddings included."""
    idx = range(len(embedded.episodes)) if which is None else which
    eps, img, cap = [], [], []
    for i in idx:
        ep = embedded.episodes[i]
        k = ep.stage_indices(stages)
        eps.append(ep.at_stages(stages))
        img.append(embedded.image_emb[i][k])
        if embedded.caption_emb is not None:
            cap.append(embedded.caption_emb[i][k])
    return EmbeddedEpisodes(
        tuple(eps), tuple(img), tuple(cap) if embedded.caption_emb is not None else None
    )


def distractor_goals(tasks: Sequence[str], goals: dict[str, str]) -> dict[str, str]:
    """Map each task to another present task's goal sentence (cyclic in TASK_ORDER)."""
    present = [t for t in TASK_ORDER if t in tasks] + sorted(set(tasks) - set(TASK_ORDER))
    if len(present) < 2:
        raise ValueError(f"the distractor variant needs at least 2 tasks, got {present}")
    return {t: goals[present[(i + 1) % len(present)]] for i, t in enumerate(present)}


def score(
    embedded: EmbeddedEpisodes,
    methods: Sequence[Method],
    embedder: Any,
    *,
    goals: dict[str, str] | None = None,
    baselines: dict[str, str] | None = None,
    text_embed: Any = None,
    eps: float = EPSILON,
) -> dict[str, list[EpisodeScore]]:
    """Score every method on every episode; ``goals`` overrides each task's goal sentence."""
    eps_list = embedded.episodes
    goal_of = {e.task: (goals or {}).get(e.task, e.goal) for e in eps_list}
    base_of = {t: baseline_prompt(t, baselines) for t in goal_of}
    embed_text = text_embed if text_embed is not None else embedder.embed_text
    sentences = sorted(set(goal_of.values()) | set(base_of.values()))
    clip_text = dict(zip(sentences, np.asarray(embedder.embed_text(sentences)), strict=True))
    cap_text = (
        dict(zip(sentences, np.asarray(embed_text(sentences)), strict=True))
        if text_embed is not None
        else clip_text
    )
    out: dict[str, list[EpisodeScore]] = {}
    for m in methods:
        if m.kind == "caption" and embedded.caption_emb is None:
            raise ValueError(f"method {m.key!r} needs a captioner; none was configured")
        rows = []
        for i, ep in enumerate(eps_list):
            goal = goal_of[ep.task]
            phi = episode_potentials(
                m,
                embedded.image_emb[i],
                cap_text[goal] if m.kind == "caption" else clip_text[goal],
                baseline_emb=clip_text[base_of[ep.task]],
                caption_emb=embedded.caption_emb[i] if embedded.caption_emb else None,
            )
            rows.append(
                EpisodeScore(
                    task=ep.task,
                    seed=ep.seed,
                    method=m.key,
                    goal=goal,
                    stages=ep.stages,
                    progress=ep.progress,
                    potentials=phi,
                    metrics=episode_metrics(ep.stages, phi, eps),
                )
            )
        out[m.key] = rows
    return out


def measure_latency(
    method: Method,
    embedder: Any,
    frame: np.ndarray,
    goal_emb: np.ndarray,
    baseline_emb: np.ndarray | None,
    *,
    captioner: Captioner | None = None,
    repeats: int = 10,
) -> float:
    """Median seconds to turn one uint8[H, W, 3] frame into its potential (compiled, warm)."""
    x = jnp.asarray(frame[None])
    g = jnp.asarray(goal_emb)
    if method.kind == "caption":
        if captioner is None:
            raise ValueError(f"{method.key}: no captioner configured")

        def once():
            caps = captioner(np.asarray(frame[None]))
            return pot.caption_potential(jnp.asarray(embedder.embed_text(caps)), g)

    else:
        b = jnp.asarray(baseline_emb if baseline_emb is not None else goal_emb)
        alpha = jnp.float32(method.alpha)
        once = lambda: _frame_potential(
            x, g, b, alpha, embed=embedder.embed_images, kind=method.kind
        )
    jax.block_until_ready(once())  # compile + warm up
    times = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        jax.block_until_ready(once())
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


@functools.partial(jax.jit, static_argnames=("embed", "kind"))
def _frame_potential(x, goal, baseline, alpha, *, embed, kind):
    """Frames -> potentials, embedding included; alpha is traced, so methods of one kind share
    one compiled function (four CLIP-direct alphas, one compile)."""
    e = embed(x)
    if kind == "clip_direct":
        return pot.clip_direct_potential(e, goal, e[0], alpha)
    return pot.vlmrm_potential(e, goal, baseline, alpha)
