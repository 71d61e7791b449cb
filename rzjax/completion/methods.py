"""The potentials the benchmark compares, evaluated on cached keyframes.

The potential formulas themselves live in ``rzjax.reward.potentials`` (the ones training
uses); this module only decides which frames, sentences and prompts feed them, and times them.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from rzjax.reward import potentials as pot

__all__ = [
    "BASELINE_PROMPTS",
    "GENERIC_BASELINE",
    "Captioner",
    "Method",
    "baseline_prompt",
    "default_methods",
    "embed_all_frames",
    "episode_potentials",
    "measure_latency",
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
