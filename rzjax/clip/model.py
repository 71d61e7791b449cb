"""CLIP ViT image and text towers as pure functions over a nested-dict parameter pytree.

Parameter layout (x @ W convention, every Linear stored [in, out]; blocks stacked on a leading
layer axis so the towers run as one `lax.scan`):

    visual: patch_w [p*p*3, W] (rows in (row, col, channel) patch order), class_emb [W],
            pos_emb [grid**2+1, W], ln_pre, blocks, ln_post, proj [W, E]
    text:   token_emb [V, W], pos_emb [77, W], blocks, ln_final, proj [W, E]
    logit_scale: [] (log of the similarity scale)
    blocks: ln1, qkv_w [L, W, 3W], qkv_b [L, 3W], out_w [L, W, W], out_b [L, W], ln2,
            fc1_w [L, W, 4W], fc1_b [L, 4W], fc2_w [L, 4W, W], fc2_b [L, W]
    ln*: {"scale": [..., W], "bias": [..., W]}
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from rzjax.clip.checks import check_batch, check_tokens
from rzjax.clip.config import CLIPConfig
from rzjax.clip.layers import (
    activation_fn,
    cast_weights,
    dense,
    layer_norm,
    resolve_attention,
    transformer,
)
from rzjax.clip.preprocess import preprocess


def _ln_shape(*lead, width):
    return {"scale": (*lead, width), "bias": (*lead, width)}


def _block_shapes(layers: int, width: int, mlp: int) -> dict:
    return {
        "ln1": _ln_shape(layers, width=width),
        "qkv_w": (layers, width, 3 * width),
        "qkv_b": (layers, 3 * width),
        "out_w": (layers, width, width),
        "out_b": (layers, width),
        "ln2": _ln_shape(layers, width=width),
        "fc1_w": (layers, width, mlp),
        "fc1_b": (layers, mlp),
        "fc2_w": (layers, mlp, width),
        "fc2_b": (layers, width),
    }


def param_shapes(config: CLIPConfig) -> dict:
    """Nested dict of the shape of every parameter for `config`."""
    vw, tw, e = config.vision_width, config.text_width, config.embed_dim
    return {
        "visual": {
            "patch_w": (3 * config.patch_size**2, vw),
            "class_emb": (vw,),
            "pos_emb": (config.vision_tokens, vw),
            "ln_pre": _ln_shape(width=vw),
            "blocks": _block_shapes(config.vision_layers, vw, config.mlp_ratio * vw),
            "ln_post": _ln_shape(width=vw),
            "proj": (vw, e),
        },
        "text": {
            "token_emb": (config.vocab_size, tw),
            "pos_emb": (config.context_length, tw),
            "blocks": _block_shapes(config.text_layers, tw, config.mlp_ratio * tw),
            "ln_final": _ln_shape(width=tw),
            "proj": (tw, e),
        },
        "logit_scale": (),
    }


def _is_shape(x) -> bool:
    return isinstance(x, tuple) and all(isinstance(d, int) for d in x)


def init_params(config: CLIPConfig, rng: jax.Array) -> dict:
    """Random parameters (test fixture only: these are NOT CLIP weights)."""
    return _init_params(config, rng)


@functools.partial(jax.jit, static_argnums=0)
def _init_params(config: CLIPConfig, rng: jax.Array) -> dict:
    paths, treedef = jax.tree_util.tree_flatten_with_path(param_shapes(config), is_leaf=_is_shape)
    sizes = [math.prod(shape) for _, shape in paths]
    # One random draw for everything keeps the compile small (one threefry, not one per leaf).
    noise = jax.random.normal(rng, (sum(sizes),), jnp.float32)
    leaves, offset = [], 0
    for (path, shape), size in zip(paths, sizes, strict=True):
        z = noise[offset : offset + size].reshape(shape)
        offset += size
        name = jax.tree_util.keystr(path)
        if name.endswith("['scale']"):
            leaves.append(1.0 + 0.1 * z)
        elif name.endswith("_b']") or name.endswith("['bias']"):
            leaves.append(0.02 * z)
        elif name == "['logit_scale']":
            leaves.append(jnp.asarray(math.log(1 / 0.07), jnp.float32))
        else:
            fan_in = shape[-2] if len(shape) >= 2 and "emb" not in name else shape[-1]
            leaves.append(z * fan_in**-0.5)
    return jax.tree_util.tree_unflatten(treedef, leaves)


def _l2_normalise(x):
    x = x.astype(jnp.float32)
    return x * jax.lax.rsqrt(jnp.sum(jnp.square(x), axis=-1, keepdims=True) + 1e-12)


def _check_impl(impl: str):
    resolve_attention(impl, jnp.float32)


def encode_image(params, pixels, config: CLIPConfig, dtype=jnp.float32, *,
                 attention: str = "auto", unroll: int | bool = 1, normalize: bool = True):
    """Image embeddings float32[B, E] (L2-normalised) from `preprocess` output float[B, S, S, 3]."""
    _check_impl(attention)
    s, p, w = config.image_size, config.patch_size, config.vision_width
    if pixels.ndim != 4 or tuple(pixels.shape[1:]) != (s, s, 3):
        raise ValueError(
            f"encode_image expects float pixels [B, {s}, {s}, 3] (NHWC, the output of "
            f"preprocess), got shape {tuple(pixels.shape)}"
        )
    if not jnp.issubdtype(pixels.dtype, jnp.floating):
        raise TypeError(
            f"encode_image expects normalised float pixels, got dtype {pixels.dtype}; "
            "run rzjax.clip.preprocess (or use embed_frames) on uint8 frames first"
        )
    check_batch(pixels.shape[0], "images", "encode_image")
    vp = cast_weights(params["visual"], dtype)
    b, g = pixels.shape[0], config.grid
    # Patch embedding as one matmul: cut the image into non-overlapping p x p patches.
    x = pixels.astype(dtype).reshape(b, g, p, g, p, 3).transpose(0, 1, 3, 2, 4, 5)
    x = dense(x.reshape(b, g * g, p * p * 3), vp["patch_w"], None, dtype)
    cls = jnp.broadcast_to(vp["class_emb"], (b, 1, w))
    x = jnp.concatenate([cls, x], axis=1) + vp["pos_emb"]
    x = layer_norm(x, vp["ln_pre"], config.ln_eps, dtype)
    x = transformer(
        x, vp["blocks"], heads=config.vision_heads, causal=False,
        act=activation_fn(config.activation), eps=config.ln_eps, dtype=dtype,
        impl=attention, unroll=unroll,
    )
    x = layer_norm(x[:, 0], vp["ln_post"], config.ln_eps, dtype)
    emb = dense(x, vp["proj"], None, dtype)
    return _l2_normalise(emb) if normalize else emb.astype(jnp.float32)


def encode_text(params, tokens, config: CLIPConfig, dtype=jnp.float32, *,
                attention: str = "auto", unroll: int | bool = 1, normalize: bool = True):
    """Text embeddings float32[N, E] (L2-normalised) from token ids int[N, context_length].

    Empty batches and (on concrete inputs, not under jit) ids outside [0, vocab_size) raise.
    """
    _check_impl(attention)
    if not isinstance(tokens, jax.Array | np.ndarray):
        tokens = np.asarray(tokens)
    if tokens.ndim != 2 or tokens.shape[1] != config.context_length:
        raise ValueError(
            f"encode_text expects tokens int[N, {config.context_length}], "
            f"got shape {tuple(tokens.shape)}"
        )
    if not jnp.issubdtype(tokens.dtype, jnp.integer):
        raise TypeError(f"encode_text expects integer token ids, got dtype {tokens.dtype}")
    check_batch(tokens.shape[0], "texts", "encode_text")
    check_tokens(tokens, config.vocab_size)  # concrete inputs only (see rzjax.clip.checks)
    tp = cast_weights(params["text"], dtype)
    x = jnp.take(tp["token_emb"], tokens, axis=0) + tp["pos_emb"]
    x = transformer(
        x, tp["blocks"], heads=config.text_heads, causal=True,
        act=activation_fn(config.activation), eps=config.ln_eps, dtype=dtype,
        impl=attention, unroll=unroll,
    )
    # EOT pooling: EOT (49407) has the largest id, argmax returns its first occurrence.
    eot = jnp.argmax(tokens, axis=-1)
    x = jnp.take_along_axis(x, eot[:, None, None], axis=1)[:, 0]
    # LayerNorm is per position, so normalising only the pooled token is exact.
    x = layer_norm(x, tp["ln_final"], config.ln_eps, dtype)
    emb = dense(x, tp["proj"], None, dtype)
    return _l2_normalise(emb) if normalize else emb.astype(jnp.float32)


def logits(params, image_emb, text_emb):
    """Similarity logits [B, N] = exp(logit_scale) * image_emb @ text_emb.T (checkpoint scale)."""
    scale = jnp.exp(params["logit_scale"].astype(jnp.float32))
    return scale * jnp.einsum(
        "bd,nd->bn", image_emb, text_emb, precision=jax.lax.Precision.HIGHEST
    )


def embed_frames(params, frames, config: CLIPConfig, dtype=jnp.float32, **kwargs):
    """preprocess + encode_image: uint8/float[0,1] frames [B, H, W, 3] -> float32[B, E].

    Float frames outside [0, 1] raise ValueError when concrete (the check is skipped under
    jit/vmap, where the values are unknown); uint8 frames are always accepted.
    """
    return encode_image(params, preprocess(frames, config), config, dtype, **kwargs)


def num_params(params) -> int:
    """Total parameter count."""
    return int(sum(np.prod(x.shape) for x in jax.tree_util.tree_leaves(params)))
