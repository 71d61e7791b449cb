"""Reward-Zero potentials Phi(s): pure functions of (L2-normalised) embeddings.

All functions take a batch of image (or caption) embeddings ``[B, D]`` and return ``float32[B]``.
Inputs are re-normalised defensively, so bf16 round-off of the encoder never leaks into the
cosines. Weights (``alpha``) have no default here: they come from ``RewardZeroConfig``.
"""

from __future__ import annotations

import jax.numpy as jnp


def l2_normalize(x: jnp.ndarray, axis: int = -1, eps: float = 1e-8) -> jnp.ndarray:
    """``x / ||x||`` along ``axis`` (float32)."""
    x = jnp.asarray(x, jnp.float32)
    return x / jnp.maximum(jnp.linalg.norm(x, axis=axis, keepdims=True), eps)


def cosine(a: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
    """Row-wise cosine similarity; ``b`` may be one vector ``[D]`` or a batch ``[B, D]``."""
    return jnp.sum(l2_normalize(a) * l2_normalize(b), axis=-1)


def ensemble_embedding(text_embs: jnp.ndarray) -> jnp.ndarray:
    """Prompt ensemble: mean of the normalised sentence embeddings ``[N, D]``, renormalised."""
    text_embs = jnp.atleast_2d(text_embs)
    return l2_normalize(jnp.mean(l2_normalize(text_embs), axis=0))


def clip_direct_potential(
    image_emb: jnp.ndarray, goal_emb: jnp.ndarray, s0_emb: jnp.ndarray, alpha: float
) -> jnp.ndarray:
    """Phi = alpha*cos(f_I(s), f_T(g)) - (1-alpha)*cos(f_I(s), f_I(s0)) (Reward-Zero eq. 6)."""
    return alpha * cosine(image_emb, goal_emb) - (1.0 - alpha) * cosine(image_emb, s0_emb)


def vlmrm_potential(
    image_emb: jnp.ndarray,
    goal_embs: jnp.ndarray,
    baseline_embs: jnp.ndarray,
    alpha: float,
) -> jnp.ndarray:
    """VLM-RM goal-baseline projection: R = 1 - 0.5*||(x - g) P||^2.

    g, b are the means of the normalised goal / baseline prompt embeddings (not renormalised,
    as in VLM-RM's ``CLIPReward``); d = g - b; P = alpha*d d^T/||d||^2 + (1-alpha)*I.
    ``alpha = 0`` with one prompt reduces to plain cosine similarity.
    """
    x = l2_normalize(image_emb)
    g = jnp.mean(l2_normalize(jnp.atleast_2d(goal_embs)), axis=0)
    b = jnp.mean(l2_normalize(jnp.atleast_2d(baseline_embs)), axis=0)
    d = g - b
    u = d / jnp.maximum(jnp.linalg.norm(d), 1e-8)
    y = x - g
    # (x-g) P = alpha*<y,u>u + (1-alpha)*y, computed without materialising the D x D matrix.
    proj = alpha * jnp.sum(y * u, axis=-1, keepdims=True) * u + (1.0 - alpha) * y
    return 1.0 - 0.5 * jnp.sum(proj * proj, axis=-1)


def caption_potential(caption_emb: jnp.ndarray, goal_emb: jnp.ndarray) -> jnp.ndarray:
    """Phi = cos(e_state, e_goal) for text embeddings of state captions (method section eq. 1)."""
    return cosine(caption_emb, goal_emb)
