"""Fused Pallas attention (interpret mode on CPU) against the XLA reference path."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rzjax.clip import get_config, init_params
from rzjax.clip.layers import ATTENTION_IMPLS, _attention_xla, resolve_attention
from rzjax.clip.model import encode_image, encode_text
from rzjax.clip.pallas_attention import fused_attention, split_biased_qkv


def _inputs(b, t, w, dtype, seed=0):
    k1, k2 = jax.random.split(jax.random.PRNGKey(seed))
    qkv = jax.random.normal(k1, (b, t, 3 * w), jnp.float32)
    bias = 0.5 * jax.random.normal(k2, (3 * w,), jnp.float32)
    return qkv.astype(dtype), bias.astype(dtype)


def _reference(qkv, bias, heads, causal, dtype):
    q, k, v = split_biased_qkv(qkv, bias, heads)
    b, t, w3 = qkv.shape
    return _attention_xla(q, k, v, causal, dtype).reshape(b, t, w3 // 3)


@pytest.mark.parametrize(
    "b,t,heads,w,causal",
    [(3, 50, 4, 256, False),   # image tower shape (T=50 padded to 64), odd batch
     (1, 50, 2, 128, False),   # single image: the padded tail runs past the array end
     (2, 77, 2, 128, True),    # text tower: causal, T=77 padded to 128
     (2, 7, 2, 48, False)],    # Dh=24 is padded to 32 too
)
def test_matches_xla_fp32(b, t, heads, w, causal):
    qkv, bias = _inputs(b, t, w, jnp.float32)
    out = fused_attention(qkv, bias, heads, causal=causal, interpret=True)
    ref = _reference(qkv, bias, heads, causal, jnp.float32)
    assert out.shape == (b, t, w) and out.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(out), np.asarray(ref), atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("t,causal", [(50, False), (77, True)])
def test_matches_xla_bf16(t, causal):
    qkv, bias = _inputs(2, t, 256, jnp.bfloat16, seed=1)
    out = fused_attention(qkv, bias, 4, causal=causal, interpret=True)
    assert out.dtype == jnp.bfloat16
    ref32 = _reference(qkv.astype(jnp.float32), bias.astype(jnp.float32), 4, causal,
                       jnp.float32)
    ref16 = _reference(qkv, bias, 4, causal, jnp.bfloat16)
    scale = float(jnp.max(jnp.abs(ref32)))
    err = float(jnp.max(jnp.abs(out.astype(jnp.float32) - ref32)))
    err_xla = float(jnp.max(jnp.abs(ref16.astype(jnp.float32) - ref32)))
    assert err <= 2e-2 * scale, (err, scale)
    # The kernel adds the bias in fp32, so it must not be less accurate than the bf16 XLA path.
    assert err <= 1.5 * err_xla + 1e-3, (err, err_xla)


def test_heads_per_program_and_padding_do_not_leak():
    # The padded key rows hold bias-only values: a wrong key mask would change every output.
    qkv, bias = _inputs(2, 50, 256, jnp.float32, seed=2)
    bias = bias.at[256:512].set(50.0)  # huge k bias: unmasked padded keys would dominate
    one = fused_attention(qkv, bias, 4, interpret=True)
    two = fused_attention(qkv, bias, 4, interpret=True, heads_per_program=2)
    ref = _reference(qkv, bias, 4, False, jnp.float32)
    np.testing.assert_allclose(np.asarray(one), np.asarray(ref), atol=1e-5, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(two), np.asarray(one), atol=0, rtol=0)


def test_jit_and_vmap():
    qkv, bias = _inputs(4, 50, 128, jnp.float32, seed=3)
    f = jax.jit(lambda a, b: fused_attention(a, b, 2, interpret=True))
    ref = _reference(qkv, bias, 2, False, jnp.float32)
    np.testing.assert_allclose(np.asarray(f(qkv, bias)), np.asarray(ref), atol=1e-5, rtol=1e-5)
    stacked = qkv.reshape(2, 2, 50, 384)
    out = jax.vmap(f, in_axes=(0, None))(stacked, bias)  # folds into the kernel batch
    np.testing.assert_allclose(np.asarray(out).reshape(4, 50, 128), np.asarray(ref),
                               atol=1e-5, rtol=1e-5)
    biases = jnp.stack([bias, bias + 1.0])
    out = jax.vmap(f, in_axes=(0, 0))(stacked, biases)  # per-example bias: one launch each
    ref2 = _reference(stacked[1], biases[1], 2, False, jnp.float32)
    np.testing.assert_allclose(np.asarray(out[1]), np.asarray(ref2), atol=1e-5, rtol=1e-5)


def test_bad_inputs_raise():
    qkv, bias = _inputs(2, 50, 128, jnp.float32)
    with pytest.raises(ValueError, match=r"\[B, T, 3W\]"):
        fused_attention(qkv[0], bias, 2, interpret=True)
    with pytest.raises(ValueError, match="not divisible by heads"):
        fused_attention(qkv, bias, 3, interpret=True)
    with pytest.raises(ValueError, match="3 \\* width"):
        fused_attention(qkv[..., :-1], bias, 2, interpret=True)
    with pytest.raises(ValueError, match="bias must have shape"):
        fused_attention(qkv, bias[:-3], 2, interpret=True)
    with pytest.raises(ValueError, match="heads_per_program"):
        fused_attention(qkv, bias, 2, interpret=True, heads_per_program=3)
    with pytest.raises(ValueError, match="exceeds 256"):  # GPU path only: checked at trace time
        fused_attention(jax.ShapeDtypeStruct((2, 257, 192), jnp.bfloat16),
                        jax.ShapeDtypeStruct((192,), jnp.bfloat16), 1)
    with pytest.raises(ValueError, match="int32"):
        fused_attention(jax.ShapeDtypeStruct((1 << 20, 64, 96), jnp.bfloat16),
                        jax.ShapeDtypeStruct((96,), jnp.bfloat16), 1)


def test_wiring_in_the_towers():
    assert "pallas" in ATTENTION_IMPLS
    assert resolve_attention("pallas", jnp.bfloat16) == "pallas"
    assert resolve_attention("auto", jnp.float32, 50) == "xla"  # fp32 never picks the kernel
    config = get_config("tiny")
    params = init_params(config, jax.random.PRNGKey(0))
    pixels = jax.random.normal(jax.random.PRNGKey(1),
                               (2, config.image_size, config.image_size, 3))
    a = encode_image(params, pixels, config, attention="xla")
    b = encode_image(params, pixels, config, attention="pallas")
    cos = np.sum(np.asarray(a) * np.asarray(b), axis=-1)
    assert cos.min() >= 0.9999, cos
    tokens = jnp.asarray(np.random.default_rng(0).integers(1, 200, (2, config.context_length)),
                         jnp.int32)
    ta = encode_text(params, tokens, config, attention="xla")
    tb = encode_text(params, tokens, config, attention="pallas")
    assert np.sum(np.asarray(ta) * np.asarray(tb), axis=-1).min() >= 0.9999


@pytest.mark.gpu
@pytest.mark.skipif(jax.default_backend() != "gpu", reason="the compiled Triton kernel needs a GPU")
@pytest.mark.parametrize("dtype,t,causal", [(jnp.bfloat16, 50, False), (jnp.float32, 50, False),
                                            (jnp.bfloat16, 77, True)])
def test_compiled_kernel_matches_interpret_on_gpu(dtype, t, causal):
    qkv, bias = _inputs(5, t, 768, dtype, seed=4)
    out = fused_attention(qkv, bias, 12, causal=causal)
    ref = fused_attention(qkv, bias, 12, causal=causal, interpret=True)
    tol = 1e-5 if dtype == jnp.float32 else 2e-2
    np.testing.assert_allclose(np.asarray(out, np.float32), np.asarray(ref, np.float32),
                               atol=tol, rtol=tol)
