"""CLIP image preprocessing inside jit: shortest-side bicubic resize, centre crop, mean/std.

Matches OpenAI's `_transform` / transformers' `CLIPImageProcessor` (PIL bicubic with
antialiasing): the resize is done as two separable passes (width first, then height, like PIL),
each clamped to the 0..255 range as PIL does; for uint8 input each pass is also rounded.
The centre crop uses transformers' `(size - crop) // 2` offset and is folded into the resampling
translation, so only the cropped pixels are computed.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from rzjax.clip.checks import check_batch, check_frames
from rzjax.clip.config import CLIP_MEAN, CLIP_STD, CLIPConfig


def resize_shape(height: int, width: int, size: int) -> tuple[int, int]:
    """Shortest side -> `size`, long side int(size * long / short) (truncated, like HF)."""
    if width <= height:
        return int(size * height / width), size
    return size, int(size * width / height)


def _resample_axis(x, axis: int, new_len: int, offset: int, out_len: int, as_uint8: bool):
    """Bicubic-antialiased resize of one axis to `new_len`, then crop [offset, offset+out_len)."""
    old_len = x.shape[axis]
    if new_len == old_len:  # pure crop: PIL returns the image unchanged for an equal size
        return jax.lax.slice_in_dim(x, offset, offset + out_len, axis=axis)
    shape = list(x.shape)
    shape[axis] = out_len
    y = jax.image.scale_and_translate(
        x, shape, (axis,), jnp.array([new_len / old_len], jnp.float32),
        jnp.array([-float(offset)], jnp.float32), method="cubic", antialias=True,
    )
    if as_uint8:  # PIL resamples 8-bit images pass by pass with round-half-up and clamp
        y = jnp.floor(y + 0.5)
    return jnp.clip(y, 0.0, 255.0)


def preprocess(frames, config: CLIPConfig):
    """uint8 or float-in-[0,1] frames [B, H, W, 3] (or one [H, W, 3]) -> float32[B, S, S, 3].

    Float frames outside [0, 1] and empty batches raise ValueError; the value check runs only
    on concrete inputs (NumPy, or jax arrays outside jit/vmap), see `rzjax.clip.checks`.
    """
    if not isinstance(frames, jax.Array | np.ndarray):
        frames = np.asarray(frames)
    if frames.ndim == 3:
        frames = frames[None]
    if frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(
            f"preprocess expects RGB frames [B, H, W, 3] or [H, W, 3] (NHWC), "
            f"got shape {tuple(frames.shape)}"
        )
    check_batch(frames.shape[0], "frames", "preprocess")
    check_frames(frames)  # on the host copy when given one: no device round trip
    frames = jnp.asarray(frames)
    if frames.dtype == jnp.uint8:
        x, as_uint8 = frames.astype(jnp.float32), True
    elif jnp.issubdtype(frames.dtype, jnp.floating):
        x, as_uint8 = frames.astype(jnp.float32) * 255.0, False
    else:
        raise TypeError(
            f"preprocess expects uint8 frames or floats in [0, 1], got dtype {frames.dtype}"
        )
    _, h, w, _ = frames.shape
    s = config.image_size
    if h < 1 or w < 1:
        raise ValueError(f"preprocess got an empty frame of shape {tuple(frames.shape)}")
    if (h, w) != (s, s):
        nh, nw = resize_shape(h, w, s)
        x = _resample_axis(x, 2, nw, (nw - s) // 2, s, as_uint8)
        x = _resample_axis(x, 1, nh, (nh - s) // 2, s, as_uint8)
    mean = np.asarray(CLIP_MEAN, np.float32) * 255.0
    inv_std = 1.0 / (np.asarray(CLIP_STD, np.float32) * 255.0)
    return (x - mean) * inv_std
