"""Transformer building blocks shared by the CLIP image and text towers (plain JAX)."""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
from jax import lax

from rzjax.clip.config import ATTENTION_IMPLS, PALLAS_MAX_SEQ


def precision_for(dtype) -> lax.Precision:
    """fp32 means true fp32 (no TF32 on GPU); low-precision dtypes use the fast default."""
    return lax.Precision.HIGHEST if jnp.dtype(dtype) == jnp.float32 else lax.Precision.DEFAULT


def layer_norm(x, p, eps: float, out_dtype):
    """LayerNorm computed in fp32 (biased variance, affine), cast to `out_dtype`."""
    x = x.astype(jnp.float32)
    mean = jnp.mean(x, axis=-1, keepdims=True)
    centred = x - mean
    var = jnp.mean(jnp.square(centred), axis=-1, keepdims=True)
    y = centred * lax.rsqrt(var + eps)
    y = y * p["scale"].astype(jnp.float32) + p["bias"].astype(jnp.float32)
    return y.astype(out_dtype)


def dense(x, w, b, dtype):
    """x @ w (+ b) with the result in `dtype` (GPU tensor cores accumulate in fp32 anyway)."""
    y = jnp.einsum(
        "...i,io->...o", x, w, precision=precision_for(dtype), preferred_element_type=dtype
    )
    return y if b is None else y + b


def activation_fn(name: str):
    """QuickGELU (OpenAI weights) or exact erf GELU (most LAION weights)."""
    if name == "quick_gelu":
        return lambda x: x * jax.nn.sigmoid(1.702 * x)
    if name == "gelu":
        return lambda x: jax.nn.gelu(x, approximate=False)
    raise ValueError(f"unknown activation {name!r}; valid: 'quick_gelu', 'gelu'")


def _attention_xla(q, k, v, causal: bool, dtype):
    """Softmax attention on [B, T, H, Dh] with fp32 scores and softmax."""
    scale = q.shape[-1] ** -0.5
    scores = jnp.einsum(
        "bqhd,bkhd->bhqk", q, k, precision=precision_for(dtype),
        preferred_element_type=jnp.float32,
    )
    scores = scores * scale
    if causal:
        t = q.shape[1]
        allowed = jnp.tril(jnp.ones((t, t), dtype=bool))
        scores = jnp.where(allowed, scores, jnp.finfo(jnp.float32).min)
    probs = jax.nn.softmax(scores, axis=-1).astype(dtype)
    return jnp.einsum(
        "bhqk,bkhd->bqhd", probs, v, precision=precision_for(dtype), preferred_element_type=dtype
    )


def resolve_attention(impl: str, dtype, seq_len: int | None = None) -> str:
    """'auto' -> on GPU in bf16/fp16, the fused Pallas kernel for sequences up to 256 tokens
    (faster than cuDNN there: one launch with the whole score tile on chip) and cuDNN flash
    attention beyond; the XLA einsum/softmax path otherwise (CPU, fp32)."""
    if impl not in ATTENTION_IMPLS:
        raise ValueError(f"unknown attention impl {impl!r}; valid: {ATTENTION_IMPLS}")
    if impl != "auto":
        return impl
    low_precision = jnp.dtype(dtype) in (jnp.dtype(jnp.bfloat16), jnp.dtype(jnp.float16))
    if not (low_precision and jax.default_backend() == "gpu"):
        return "xla"
    return "pallas" if seq_len is not None and seq_len <= PALLAS_MAX_SEQ else "cudnn"


def attention(x, blk, heads: int, causal: bool, dtype, impl: str):
    """Multi-head self-attention with one fused QKV projection (q, k, v order as OpenAI)."""
    b, t, w = x.shape
    chosen = resolve_attention(impl, dtype, t)
    if chosen == "pallas":
        # One bias-free gemm; the kernel adds the bias on load, so the 3W-wide output is read
        # once. Off GPU the kernel runs in Pallas interpret mode (slow, exact) so CPU tests
        # exercise the same code.
        # Lazy import: a Pallas/Triton API change must not break the xla and cudnn paths.
        try:
            from rzjax.clip.pallas_attention import fused_attention
        except ImportError as e:
            if impl == "pallas":
                raise
            warnings.warn(f"Pallas attention unavailable ({e}); using cuDNN", stacklevel=2)
            return attention(x, blk, heads, causal, dtype, "cudnn")
        qkv = dense(x, blk["qkv_w"], None, dtype)
        o = fused_attention(qkv, blk["qkv_b"].astype(qkv.dtype), heads, causal=causal,
                            interpret=jax.default_backend() != "gpu")
        return dense(o, blk["out_w"], blk["out_b"], dtype)
    if chosen == "cudnn":
        # Three matmuls on slices of the fused weight give dense [B, T, H, Dh] outputs that cuDNN
        # reads in place; slicing one fused [B, T, 3, H, Dh] output would force three copies.
        q, k, v = (dense(x, blk["qkv_w"][:, i * w:(i + 1) * w], blk["qkv_b"][i * w:(i + 1) * w],
                         dtype).reshape(b, t, heads, w // heads) for i in range(3))
    else:
        qkv = dense(x, blk["qkv_w"], blk["qkv_b"], dtype).reshape(b, t, 3, heads, w // heads)
        q, k, v = qkv[:, :, 0], qkv[:, :, 1], qkv[:, :, 2]
    o = None
    if chosen == "cudnn":
        try:
            o = jax.nn.dot_product_attention(q, k, v, is_causal=causal, implementation="cudnn")
        except (RuntimeError, NotImplementedError, ValueError) as e:
            if impl == "cudnn":
                raise
            warnings.warn(f"cuDNN attention unavailable ({e}); using XLA attention", stacklevel=2)
    if o is None:
        o = _attention_xla(q, k, v, causal, dtype)
    return dense(o.reshape(b, t, w), blk["out_w"], blk["out_b"], dtype)


def residual_block(x, blk, *, heads, causal, act, eps, dtype, impl):
    """Pre-LN block: x + Attn(LN1(x)); x + MLP(LN2(x))."""
    x = x + attention(layer_norm(x, blk["ln1"], eps, dtype), blk, heads, causal, dtype, impl)
    h = dense(layer_norm(x, blk["ln2"], eps, dtype), blk["fc1_w"], blk["fc1_b"], dtype)
    return x + dense(act(h), blk["fc2_w"], blk["fc2_b"], dtype)


def transformer(x, blocks, *, heads, causal, act, eps, dtype, impl, unroll):
    """Run the stacked blocks (leading layer axis) with lax.scan; `unroll=True` unrolls fully."""

    def body(carry, blk):
        return residual_block(
            carry, blk, heads=heads, causal=causal, act=act, eps=eps, dtype=dtype, impl=impl
        ), None

    x, _ = lax.scan(body, x, blocks, unroll=unroll)
    return x


def cast_weights(tree, dtype):
    """Cast matmul weights/biases to the compute dtype; LayerNorm params stay fp32."""

    def cast(path, leaf):
        is_ln = any(getattr(k, "key", None) in ("ln1", "ln2", "ln_pre", "ln_post", "ln_final")
                    for k in path)
        return leaf.astype(jnp.float32) if is_ln else leaf.astype(dtype)

    return jax.tree_util.tree_map_with_path(cast, tree)
