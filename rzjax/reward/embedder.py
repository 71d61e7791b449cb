"""Adapter from a loaded CLIP (or any image/text embedder) to what the reward needs."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from rzjax.clip.config import describe


class Embedder(Protocol):
    """What the wrapper calls: a pure image embedder and a host text embedder."""

    name: str
    image_size: int

    def embed_images(self, frames: jax.Array) -> jax.Array:
        """uint8[B, H, W, 3] -> float32[B, D], L2-normalised; pure, jit/vmap-able."""

    def embed_text(self, sentences: Sequence[str]) -> np.ndarray:
        """Host: list of sentences -> float32[N, D], L2-normalised."""

    def embed_tokens(self, tokens: jax.Array) -> jax.Array:
        """int32[N, 77] -> float32[N, D]; pure (for in-graph caption potentials)."""


def resolve_dtype(name: str):
    """'auto' -> bfloat16 on GPU, float32 elsewhere; or the named dtype."""
    if name == "auto":
        return jnp.bfloat16 if jax.default_backend() == "gpu" else jnp.float32
    return {"float32": jnp.float32, "bfloat16": jnp.bfloat16}[name]


class ClipEmbedder:
    """Wraps ``rzjax.clip.LoadedCLIP`` ``(params, config, tokenizer)``; params are closed over."""

    def __init__(self, loaded: Any, dtype: Any = jnp.float32, attention: str = "auto"):
        from rzjax import clip as rzclip  # local: the reward is importable without CLIP

        params, config, tokenizer = loaded
        self._clip = rzclip
        self._params, self._config, self._tokenizer = params, config, tokenizer
        self._dtype = dtype
        self._attention = attention
        self.image_size = int(config.image_size)
        self.name = describe(config)  # the CLIP label; the fixture's says RANDOM WEIGHTS

    @property
    def config(self) -> Any:
        """The CLIP configuration."""
        return self._config

    def embed_images(self, frames: jax.Array) -> jax.Array:
        """uint8[B, H, W, 3] -> float32[B, D] (CLIP preprocess + image tower)."""
        emb = self._clip.embed_frames(self._params, frames, self._config, self._dtype,
                                     attention=self._attention)
        return jnp.asarray(emb, jnp.float32)

    def embed_tokens(self, tokens: jax.Array) -> jax.Array:
        """int32[N, 77] -> float32[N, D] (CLIP text tower)."""
        emb = self._clip.encode_text(self._params, tokens, self._config, self._dtype,
                                     attention=self._attention)
        return jnp.asarray(emb, jnp.float32)

    def embed_text(self, sentences: Sequence[str]) -> np.ndarray:
        """Host: tokenize and encode the sentences once."""
        tokens = np.asarray(self._tokenizer(list(sentences)), np.int32)
        # Checked here: inside the jit below the ids are tracers and cannot be checked.
        self._clip.checks.check_tokens(tokens, self._config.vocab_size)
        return np.asarray(jax.jit(self.embed_tokens)(tokens), np.float32)


def as_embedder(clip: Any, dtype: Any = jnp.float32, attention: str = "auto") -> Embedder:
    """Accept an ``Embedder`` as is, or wrap a ``LoadedCLIP``-like triple."""
    if hasattr(clip, "embed_images") and hasattr(clip, "embed_text"):
        return clip
    if isinstance(clip, tuple) and len(clip) == 3:
        return ClipEmbedder(clip, dtype, attention)
    raise TypeError(
        "clip must be an rzjax.clip.LoadedCLIP (params, config, tokenizer) or an object with "
        f"embed_images / embed_text methods; got {type(clip).__name__}"
    )
