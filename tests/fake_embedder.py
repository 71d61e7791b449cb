"""A deterministic random-projection "CLIP" with the ``Embedder`` interface (a test fixture).

It is no model: labelled as a test fixture, it lets the reward's tests run without CLIP weights.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np


class FakeEmbedder:
    """Deterministic random-projection embedder with the ``Embedder`` interface (a fixture)."""

    name = "fake-embedder (RANDOM PROJECTION, test fixture, not CLIP)"

    def __init__(self, dim: int = 16, image_size: int = 32, seed: int = 0):
        self.image_size = image_size
        self._dim = dim
        self._proj = jax.random.normal(jax.random.PRNGKey(seed), (8 * 8 * 3, dim))

    def embed_images(self, frames: jax.Array) -> jax.Array:
        """uint8[B, H, W, 3] -> float32[B, D]: 8x8 average pool, projection, normalise."""
        x = jnp.asarray(frames, jnp.float32) / 255.0
        b, h, w, _ = x.shape
        x = jax.image.resize(x, (b, 8, 8, 3), "linear").reshape(b, -1)
        e = (x - 0.3) @ self._proj
        return e / jnp.linalg.norm(e, axis=-1, keepdims=True)

    def embed_tokens(self, tokens: jax.Array) -> jax.Array:
        """int32[N, L] -> float32[N, D] via a fixed projection of the token ids."""
        t = jnp.asarray(tokens, jnp.float32)[:, :8]
        e = jnp.sin(t @ jnp.ones((8, self._dim)) + jnp.arange(self._dim))
        return e / jnp.linalg.norm(e, axis=-1, keepdims=True)

    def embed_text(self, sentences: Sequence[str]) -> np.ndarray:
        """Host: a unit vector seeded by each sentence's hash."""
        out = []
        for s in sentences:
            seed = int.from_bytes(hashlib.sha256(s.encode()).digest()[:4], "little")
            v = np.random.default_rng(seed).normal(size=self._dim)
            out.append(v / np.linalg.norm(v))
        return np.asarray(out, np.float32)
