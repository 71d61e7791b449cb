"""Fused small-sequence attention for the CLIP towers (Pallas, Triton backend).

One kernel reads the *pre-bias* fused QKV gemm output [B, T, 3W] straight from HBM with the
strides of [B, T, 3, H, Dh], adds the bias, runs softmax(q k^T / sqrt(Dh)) v for one (batch,
head group) per program with the scores kept in registers, and writes only the valid [T, Dh]
rows of o [B, T, W]. T and Dh are padded to powers of two inside the kernel (Triton needs
power-of-two tensors) with masked loads and stores, so no padded copy ever touches HBM on GPU.

Built for short sequences (image tower T=50, text tower T=77 causal); T above 256 is refused
on GPU (use cuDNN there). ``interpret=True`` runs the same kernel through the Pallas
interpreter (any backend, slow, same numbers) for CPU tests. Forward only (no custom VJP):
the CLIP towers are frozen in rzjax.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax import lax
from jax.experimental import pallas as pl
from jax.experimental.pallas import triton as plgpu

from rzjax.clip.config import PALLAS_MAX_SEQ

# Triton computes pointer offsets in int32; larger inputs would wrap around silently.
_MAX_ELEMENTS = 2**31 - 1
# Finite (not -inf) so fully masked rows can never produce NaN through inf - inf.
_MASK_VALUE = -0.7 * float(jnp.finfo(jnp.float32).max)
# One program holds a [T_pad, T_pad] fp32 score tile; beyond 256 it cannot fit on chip.
_MAX_SEQ_PAD = PALLAS_MAX_SEQ


def _next_pow2(n: int) -> int:
    return 1 << max(n - 1, 0).bit_length()


def _compiler_params(num_warps: int):
    # Renamed across jax releases (TritonCompilerParams -> CompilerParams); accept either.
    cls = getattr(plgpu, "CompilerParams", None) or plgpu.TritonCompilerParams
    return cls(num_warps=num_warps, num_stages=1)


def _kernel(qkv_ref, bias_ref, o_ref, *, seq, seq_pad, width, head_dim, head_pad,
            heads_per_program, groups, causal, precision):
    # One flat grid, head groups fastest: programs that run together read neighbouring
    # 128-byte column blocks of the same image's rows (DRAM locality), and a flat x grid has no
    # 65535 limit on the batch (grid y/z have one).
    pid = pl.program_id(0)
    b, group = pid // groups, pid % groups
    rows = pl.ds(b * seq, seq_pad)
    # A row-only mask is constant along the contiguous axis, which lets Triton keep 16-byte
    # vector loads; the column term is added only when Dh itself needs padding.
    tile_ok = lax.broadcasted_iota(jnp.int32, (seq_pad, head_pad), 0) < seq
    bias_ok = None
    if head_pad != head_dim:
        tile_ok = tile_ok & (lax.broadcasted_iota(jnp.int32, (seq_pad, head_pad), 1) < head_dim)
        bias_ok = lax.broadcasted_iota(jnp.int32, (head_pad,), 0) < head_dim
    q_id = lax.broadcasted_iota(jnp.int32, (seq_pad, seq_pad), 0)
    k_id = lax.broadcasted_iota(jnp.int32, (seq_pad, seq_pad), 1)
    key_ok = k_id < seq
    if causal:
        key_ok = key_ok & (k_id <= q_id)
    scale = head_dim ** -0.5
    dtype = qkv_ref.dtype

    for j in range(heads_per_program):  # static unroll: G independent heads amortise launch cost
        head = group * heads_per_program + j

        def tile(chunk, head=head):
            # chunk 0/1/2 = q/k/v columns of this head inside the fused [.., 3W] row.
            cols = pl.ds(chunk * width + head * head_dim, head_pad)
            x = plgpu.load(qkv_ref.at[rows, cols], mask=tile_ok, other=0.0)
            bias = plgpu.load(bias_ref.at[cols], mask=bias_ok,
                              other=None if bias_ok is None else 0.0)
            return x.astype(jnp.float32) + bias.astype(jnp.float32)[None, :]

        q = (tile(0) * scale).astype(dtype)
        k = tile(1).astype(dtype)
        v = tile(2).astype(dtype)
        s = plgpu.dot(q, k, trans_b=True, precision=precision)  # fp32 accumulation
        s = jnp.where(key_ok, s, _MASK_VALUE)
        p = jnp.exp(s - jnp.max(s, axis=1)[:, None])
        p = p * (1.0 / jnp.sum(p, axis=1))[:, None]  # T reciprocals instead of T*T divides
        o = plgpu.dot(p.astype(dtype), v, precision=precision)
        plgpu.store(o_ref.at[rows, pl.ds(head * head_dim, head_pad)], o.astype(o_ref.dtype),
                    mask=tile_ok)


def _check(qkv, bias, heads: int, heads_per_program: int):
    if qkv.ndim != 3:
        raise ValueError(f"fused_attention expects qkv of shape [B, T, 3W]; got {qkv.shape}")
    b, t, w3 = qkv.shape
    if w3 % 3:
        raise ValueError(f"qkv last dim {w3} is not 3 * width (q, k, v fused)")
    w = w3 // 3
    if heads <= 0 or w % heads:
        raise ValueError(f"width {w} is not divisible by heads={heads}")
    if heads_per_program <= 0 or heads % heads_per_program:
        raise ValueError(f"heads={heads} is not divisible by heads_per_program="
                         f"{heads_per_program}")
    if bias.shape != (w3,):
        raise ValueError(f"bias must have shape ({w3},) to match qkv; got {bias.shape}")
    if not jnp.issubdtype(qkv.dtype, jnp.floating):
        raise ValueError(f"qkv must be floating point; got {qkv.dtype}")
    if t < 1 or b < 1:
        raise ValueError(f"empty batch or sequence: qkv shape {qkv.shape}")
    if (b * t + max(16, _next_pow2(t))) * w3 > _MAX_ELEMENTS:
        raise ValueError(f"qkv {qkv.shape} exceeds int32 indexing; split the batch")
    return b, t, w


@functools.partial(jax.jit, static_argnames=("heads", "causal", "interpret",
                                             "heads_per_program", "num_warps"))
def _fused_attention(qkv, bias, *, heads, causal, interpret, heads_per_program, num_warps):
    b, t, w = _check(qkv, bias, heads, heads_per_program)
    head_dim = w // heads
    # tl.dot needs every dimension >= 16.
    seq_pad, head_pad = max(16, _next_pow2(t)), max(16, _next_pow2(head_dim))
    if seq_pad > _MAX_SEQ_PAD and not interpret:
        raise ValueError(f"fused_attention keeps the whole [T, T] score tile in registers; "
                         f"T={t} (padded {seq_pad}) exceeds {_MAX_SEQ_PAD}: use attention='cudnn'")
    if num_warps is None:
        num_warps = 4 if seq_pad <= 64 else 8  # [128, 128] fp32 scores on 4 warps would spill
    flat = qkv.reshape(b * t, 3 * w)  # free: contiguous
    out_rows, out_cols = b * t, w
    if interpret:
        # The interpreter clamps out-of-range dynamic slices instead of masking them, which would
        # shift the last batch's tile; pad here (CPU only; the GPU path reads in place).
        flat = jnp.pad(flat, ((0, seq_pad - t), (0, head_pad - head_dim)))
        bias = jnp.pad(bias, (0, head_pad - head_dim))
        out_rows, out_cols = b * t + seq_pad - t, w + head_pad - head_dim
    precision = lax.Precision.HIGHEST if qkv.dtype == jnp.float32 else None
    kernel = functools.partial(
        _kernel, seq=t, seq_pad=seq_pad, width=w, head_dim=head_dim, head_pad=head_pad,
        heads_per_program=heads_per_program, groups=heads // heads_per_program, causal=causal,
        precision=precision)
    o = pl.pallas_call(
        kernel,
        out_shape=jax.ShapeDtypeStruct((out_rows, out_cols), qkv.dtype),
        grid=(b * (heads // heads_per_program),),
        compiler_params=_compiler_params(num_warps),
        interpret=interpret,
        name="clip_fused_attention",
    )(flat, bias)
    return o[: b * t, :w].reshape(b, t, w)


def fused_attention(qkv, bias, heads: int, *, causal: bool = False, interpret: bool = False,
                    heads_per_program: int = 1, num_warps: int | None = None):
    """softmax((q+bq)(k+bk)^T / sqrt(Dh)) (v+bv) from pre-bias fused QKV [B, T, 3W] -> [B, T, W]."""
    if not hasattr(qkv, "shape") or not hasattr(bias, "shape"):
        raise TypeError("fused_attention expects arrays for qkv and bias")
    _check(qkv, bias, heads, heads_per_program)  # clear errors before any tracing
    return _batchable(heads, bool(causal), bool(interpret), heads_per_program, num_warps)(qkv, bias)


@functools.cache
def _batchable(heads, causal, interpret, heads_per_program, num_warps):
    call = functools.partial(_fused_attention, heads=heads, causal=causal, interpret=interpret,
                             heads_per_program=heads_per_program, num_warps=num_warps)

    @jax.custom_batching.custom_vmap
    def run(qkv, bias):
        return call(qkv, bias)

    @run.def_vmap
    def rule(axis_size, in_batched, qkv, bias):
        qkv_batched, bias_batched = in_batched
        if bias_batched:
            # Per-example biases cannot share one launch; run the examples one after another.
            if not qkv_batched:
                qkv = jnp.broadcast_to(qkv, (axis_size, *qkv.shape))
            return lax.map(lambda a: run(*a), (qkv, bias)), True
        # Batch rows are independent, so vmapped examples fold into the kernel's batch axis.
        v, b, t, w3 = qkv.shape
        return run(qkv.reshape(v * b, t, w3), bias).reshape(v, b, t, w3 // 3), True

    return run


def split_biased_qkv(qkv, bias, heads: int):
    """Split a pre-bias fused [B, T, 3W] into biased q, k, v of shape [B, T, H, Dh]."""
    b, t, w3 = qkv.shape
    x = (qkv + bias).reshape(b, t, 3, heads, w3 // 3 // heads)
    return x[:, :, 0], x[:, :, 1], x[:, :, 2]
