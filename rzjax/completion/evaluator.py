"""The evaluator: episodes -> embeddings -> potentials -> metrics, per episode and summed.

The potential formulas are ``rzjax.reward.potentials`` (the ones training uses); a ``Method``
says which frames, sentences and prompts feed them. ``embed_episodes`` embeds every keyframe
once, ``score`` scores every (method, episode) pair for any goal assignment and
``measure_latency`` times one frame's potential.

Metrics (paper §4.1) take one episode's potentials at keyframes of increasing completion; the
reward of a transition is ``R(s_t, s_{t+1}) = Φ(s_{t+1}) − Φ(s_t)`` (undiscounted shaping, as in
the paper's table). ``counts`` sums them like the paper's table; ``summarise`` gives mean ± std
and a stratified bootstrap CI (``bootstrap_mean_ci``) for the seeded variant.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from rzjax.completion.episodes import Episode
from rzjax.reward import potentials as pot
from rzjax.reward import shaping
from rzjax.reward.calibration import span_of_potentials

__all__ = ["BASELINE_PROMPTS", "EPSILON", "METRICS", "CachedTextEmbedder", "Captioner",
           "EpisodeMetrics", "EpisodeScore", "Method", "baseline_prompt", "bonus_activation",
           "bootstrap_mean_ci", "counts", "default_methods", "embed_episodes", "episode_metrics",
           "measure_latency", "score", "spearman", "specificity", "summarise"]

EPSILON = 0.001  # the paper's FTA / J+ threshold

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


def baseline_prompt(task: str, overrides: dict[str, str] | None = None) -> str:
    """The VLM-RM baseline prompt for ``task`` (override, table above, or the generic one)."""
    if overrides and task in overrides:
        return overrides[task]
    return BASELINE_PROMPTS.get(task, GENERIC_BASELINE)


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


def default_methods(alphas: Sequence[float], vlmrm_alpha: float,
                    with_caption: bool = False) -> tuple[Method, ...]:
    """CLIP-direct for each alpha (0.7 highlighted), VLM-RM, and the caption potential if asked."""
    out = [
        Method(f"clip_direct_a{a:g}", f"CLIP-direct, alpha={a:g}"
               + (" (no baseline penalty)" if a == 1.0 else ", with baseline penalty"),
               "clip_direct", float(a), highlight=abs(a - 0.7) < 1e-9)
        for a in alphas
    ]
    out.append(Method(f"vlmrm_a{vlmrm_alpha:g}",
                      f"VLM-RM goal-baseline projection, alpha={vlmrm_alpha:g}", "vlmrm",
                      float(vlmrm_alpha)))
    if with_caption:
        out.append(Method("caption", "Caption -> text-embedding cosine", "caption"))
    return tuple(out)


# -- per-episode metrics ------------------------------------------------------------------
def _as_1d(values: Sequence[float] | np.ndarray, name: str = "potentials") -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1 or arr.shape[0] < 2:
        raise ValueError(
            f"{name} must be a 1-D sequence of at least 2 values, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contain non-finite values: {arr.tolist()}")
    return arr


def spearman(completion: Sequence[float], potentials: Sequence[float] | np.ndarray) -> float:
    """Spearman ρ between completion and potential; NaN when the potential is constant.

    A constant potential has no ranking, so ρ is undefined; callers count those separately
    instead of silently treating them as 0.
    """
    from scipy.stats import spearmanr  # local: scipy only where a rank correlation is asked

    c = _as_1d(completion, "completion")
    phi = _as_1d(potentials)
    if c.shape != phi.shape:
        raise ValueError(f"completion {c.shape} and potentials {phi.shape} differ in length")
    if np.all(phi == phi[0]) or np.all(c == c[0]):
        return math.nan
    return float(spearmanr(c, phi).statistic)


@dataclasses.dataclass(frozen=True)
class EpisodeMetrics:
    """All completion-sense metrics of one episode."""

    n_transitions: int
    fta_hits: int  # FTA: transitions with R > eps (strict)
    jump: bool  # J+: the single first->last (0 %->100 %) transition has R > eps
    monotonic: bool  # Mono: every consecutive pair strictly rises (a tie is not a rise)
    rising_fraction: float  # Mono (fraction of strictly rising pairs)
    rho: float  # Spearman, NaN if undefined
    min_reward: float
    jump_reward: float

    @property
    def fta(self) -> float:
        """Fraction of forward transitions with R > eps."""
        return self.fta_hits / self.n_transitions


def episode_metrics(completion: Sequence[float], potentials: Sequence[float] | np.ndarray,
                    eps: float = EPSILON) -> EpisodeMetrics:
    """Compute every metric of one episode (keyframes ordered by increasing completion)."""
    c = _as_1d(completion, "completion")
    if np.any(np.diff(c) <= 0):
        raise ValueError(f"completion must strictly increase, got {c.tolist()}")
    phi = _as_1d(potentials)
    rewards = np.diff(phi)  # R of each consecutive forward transition
    return EpisodeMetrics(
        n_transitions=int(rewards.shape[0]),
        fta_hits=int(np.sum(rewards > eps)),
        jump=bool(phi[-1] - phi[0] > eps),
        monotonic=bool(np.all(rewards > 0.0)),
        rising_fraction=float(np.mean(rewards > 0.0)),
        rho=spearman(c, phi),
        min_reward=float(rewards.min()),
        jump_reward=float(phi[-1] - phi[0]),
    )


# The per-episode metrics the seeded variant summarises: columns of seeded.csv and the report.
METRICS: dict[str, Callable[[EpisodeMetrics], float]] = {
    "fta": lambda m: m.fta,  # fraction of forward transitions with R > eps
    "jump": lambda m: float(m.jump),  # J+ (first->last reward > eps), 0/1
    "mono": lambda m: float(m.monotonic),  # episode strictly rising, 0/1
    "rising": lambda m: m.rising_fraction,  # fraction of rising consecutive pairs
    "rho": lambda m: m.rho,  # Spearman rho(completion, potential), NaN where undefined
}


def counts(episodes: Sequence[EpisodeMetrics]) -> dict:
    """Paper-style totals over ``episodes``: FTA x/N, J+ x/E, Mono x/E, the mean rising
    fraction and the mean rho where defined (constant potentials counted apart)."""
    if not episodes:
        raise ValueError("counts() needs at least one episode")
    rhos = np.array([m.rho for m in episodes], dtype=np.float64)
    defined = np.isfinite(rhos)
    return dict(
        fta_hits=sum(m.fta_hits for m in episodes),
        n_transitions=sum(m.n_transitions for m in episodes),
        jump=sum(int(m.jump) for m in episodes),
        mono=sum(int(m.monotonic) for m in episodes),
        n_episodes=len(episodes),
        rising=float(np.mean([m.rising_fraction for m in episodes])),
        rho=float(np.mean(rhos[defined])) if defined.any() else math.nan,
        rho_undefined=int((~defined).sum()),
    )


def specificity(true: Sequence[EpisodeScore], distractor: Sequence[EpisodeScore]) -> int:
    """Goal-specific J: episodes whose first->last reward is larger with the true goal than with
    the distractor goal (the same episodes, scored twice)."""
    return sum(int(a.metrics.jump_reward > b.metrics.jump_reward)
               for a, b in zip(true, distractor, strict=True))


def bootstrap_mean_ci(values: np.ndarray, strata: Sequence[str] | None = None, *,
                      n_boot: int = 2000, level: float = 0.95, seed: int = 0,
                      ) -> tuple[float, float]:
    """Percentile bootstrap CI of the mean of ``values`` (NaNs dropped).

    With ``strata`` (e.g. the task of each episode) resampling is done within each stratum,
    which keeps the per-task balance of the design fixed as in the real benchmark.
    """
    vals = np.asarray(values, dtype=np.float64)
    if vals.ndim != 1:
        raise ValueError(f"values must be 1-D, got shape {vals.shape}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    keep = np.isfinite(vals)
    labels = np.asarray(strata if strata is not None else ["_"] * len(vals))
    if labels.shape != vals.shape:
        raise ValueError(f"strata length {labels.shape} != values length {vals.shape}")
    vals, labels = vals[keep], labels[keep]
    if vals.size == 0:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    sums = np.zeros(n_boot)
    for s in np.unique(labels):
        g = vals[labels == s]
        sums += g[rng.integers(0, g.size, size=(n_boot, g.size))].sum(axis=1)
    lo, hi = np.quantile(sums / vals.size, [(1 - level) / 2, 1 - (1 - level) / 2])
    return float(lo), float(hi)


def summarise(values: np.ndarray, strata: Sequence[str], *, n_boot: int) -> dict:
    """mean, std (ddof=1), stratified bootstrap 95 % CI and count of the finite ``values``."""
    if len(values) != len(strata):
        raise ValueError(f"{len(values)} values but {len(strata)} strata labels")
    finite = values[np.isfinite(values)]
    lo, hi = bootstrap_mean_ci(values, strata, n_boot=n_boot)
    return dict(mean=float(finite.mean()) if finite.size else math.nan,
                std=float(finite.std(ddof=1)) if finite.size > 1 else math.nan,
                ci_low=lo, ci_high=hi, n=int(finite.size))


def bonus_activation(potentials: Sequence[np.ndarray], *, tau: float, k: float):
    """Training's completion-bonus activation σ(k (Φ̂ − τ)) (``rzjax.reward.shaping``) at every
    keyframe of one task's episodes: with the absolute τ (Φ̂ = Φ, the paper's), and with the
    relative τ (``RewardZeroConfig(tau_mode="relative")``) whose tau_span is measured on these
    episodes. Returns (tau_span or None where Φ does not rise, [(σ absolute, σ relative or
    None) per episode])."""
    try:
        span = span_of_potentials([p[0] for p in potentials], [p[-1] for p in potentials])
    except ValueError:
        span = None  # the potential does not rise: no relative threshold exists

    def sigma(phi: np.ndarray, mode: str, span: float | None) -> list[float]:
        t, kk = shaping.threshold(np.float32(phi[0]), tau_mode=mode, tau=tau, k=k, span=span)
        return np.asarray(shaping.activation(phi, t, kk), np.float64).tolist()

    return span, [(sigma(p, "absolute", None), None if span is None else
                   sigma(p, "relative", span)) for p in potentials]


# -- embeddings and scores ----------------------------------------------------------------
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


def embed_episodes(episodes: Sequence[Episode], embedder: Any, captioner: Captioner | None = None,
                   text_embed: Any = None, chunk: int = 32) -> list[Episode]:
    """``episodes`` with the embeddings of their keyframes (and of their captions, with a
    captioner); every frame is embedded once, in jit-compiled chunks of one shape."""
    if not episodes:
        raise ValueError("embed_episodes() got no episodes")
    frames = np.concatenate([e.frames for e in episodes])
    fn = jax.jit(embedder.embed_images)
    parts = []
    for i in range(0, frames.shape[0], chunk):
        part = frames[i : i + chunk]
        pad = chunk - part.shape[0] if frames.shape[0] > chunk else 0
        if pad:  # keep one compiled shape
            part = np.concatenate([part, np.repeat(part[-1:], pad, axis=0)])
        parts.append(np.asarray(fn(jnp.asarray(part)))[: chunk - pad])
    splits = np.cumsum([e.frames.shape[0] for e in episodes])[:-1]
    images = np.split(np.concatenate(parts).astype(np.float32), splits)
    captions = [None] * len(episodes)
    if captioner is not None:
        texts = list(captioner(frames))
        if len(texts) != frames.shape[0]:
            raise ValueError(f"captioner returned {len(texts)} captions for {len(frames)} frames")
        embed_text = text_embed if text_embed is not None else embedder.embed_text
        captions = np.split(np.asarray(embed_text(texts), np.float32), splits)
    return [dataclasses.replace(e, image_emb=i, caption_emb=c)
            for e, i, c in zip(episodes, images, captions, strict=True)]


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


def _potentials(method: Method, image_emb, goal_emb, baseline_emb, caption_emb) -> np.ndarray:
    """Potentials of one episode's keyframes ``image_emb`` [K, D] (row 0 = the episode start)."""
    if method.kind == "clip_direct":
        phi = pot.clip_direct_potential(image_emb, goal_emb, image_emb[0], method.alpha)
    elif method.kind == "vlmrm":
        phi = pot.vlmrm_potential(image_emb, goal_emb, baseline_emb, method.alpha)
    else:
        phi = pot.caption_potential(caption_emb, goal_emb)
    return np.asarray(phi, np.float64)


def score(episodes: Sequence[Episode], methods: Sequence[Method], embedder: Any, *, baselines,
          text_embed: Any, eps: float, goals: dict[str, str] | None = None,
          ) -> dict[str, list[EpisodeScore]]:
    """Score every method on every embedded episode; ``goals`` overrides each task's goal."""
    goal_of = {e.task: (goals or {}).get(e.task, e.goal) for e in episodes}
    base_of = {t: baseline_prompt(t, baselines) for t in goal_of}
    sentences = sorted(set(goal_of.values()) | set(base_of.values()))
    clip_text = dict(zip(sentences, np.asarray(embedder.embed_text(sentences)), strict=True))
    cap_text = clip_text
    if text_embed is not None:
        cap_text = dict(zip(sentences, np.asarray(text_embed(sentences)), strict=True))
    out: dict[str, list[EpisodeScore]] = {}
    for m in methods:
        if m.kind == "caption" and any(e.caption_emb is None for e in episodes):
            raise ValueError(f"method {m.key!r} needs a captioner; none was configured")
        rows = []
        for ep in episodes:
            goal = goal_of[ep.task]
            phi = _potentials(m, ep.image_emb,
                              cap_text[goal] if m.kind == "caption" else clip_text[goal],
                              clip_text[base_of[ep.task]], ep.caption_emb)
            rows.append(EpisodeScore(ep.task, ep.seed, m.key, goal, ep.stages, ep.progress, phi,
                                     episode_metrics(ep.stages, phi, eps)))
        out[m.key] = rows
    return out


def measure_latency(method: Method, embedder: Any, frame: np.ndarray, goal_emb: np.ndarray,
                    baseline_emb: np.ndarray, *, captioner: Captioner | None = None,
                    repeats: int) -> float:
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
        b, alpha = jnp.asarray(baseline_emb), jnp.float32(method.alpha)
        once = lambda: _frame_potential(x, g, b, alpha, embed=embedder.embed_images,
                                        kind=method.kind)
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
