"""Scoring: potentials and metrics of every (method, episode) pair, for any goal assignment."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from rzjax.completion.methods import (
    Captioner,
    Method,
    baseline_prompt,
    embed_all_frames,
    episode_potentials,
)
from rzjax.completion.metrics import EPSILON, EpisodeMetrics, episode_metrics
from rzjax.completion.paper import TASK_ORDER

if TYPE_CHECKING:  # type hints only: episodes sit in the layer below the benchmark, beside this
    from rzjax.completion.episodes import Episode

__all__ = [
    "CachedTextEmbedder",
    "EmbeddedEpisodes",
    "EpisodeScore",
    "distractor_goals",
    "embed_episodes",
    "score",
    "subset",
]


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
