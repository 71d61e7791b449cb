"""Preprocessing parity with transformers' CLIPImageProcessor (PIL bicubic, antialiased)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rzjax.clip as clip
from rzjax.clip.config import CLIP_MEAN, CLIP_STD

pytest.importorskip("transformers")
CFG = clip.get_config("tiny", image_size=224, patch_size=32)  # real input size, tiny widths
SIZES = [(300, 400), (480, 480), (224, 300), (225, 231), (64, 64)]
LEVEL = 1 / (255 * min(CLIP_STD))  # one uint8 level in normalised units


def _images(h, w, seed):
    rng = np.random.default_rng(seed)
    noise = rng.integers(0, 256, (h, w, 3)).astype(np.uint8)
    yy, xx = np.mgrid[0:h, 0:w]
    smooth = 127 + 120 * np.sin(xx[..., None] / 17.0 + np.arange(3)) * np.cos(yy[..., None] / 23.0)
    return [noise, smooth.astype(np.uint8)]


@pytest.fixture(scope="module")
def processor():
    from transformers.models.clip.image_processing_pil_clip import CLIPImageProcessorPil

    return CLIPImageProcessorPil()


def test_matches_clip_image_processor(processor):
    params = clip.init_params(CFG, jax.random.PRNGKey(0))
    embed = jax.jit(lambda x: clip.encode_image(params, x, CFG))
    for i, (h, w) in enumerate(SIZES):
        imgs = _images(h, w, i)
        ref = processor(images=imgs, return_tensors="np")["pixel_values"].transpose(0, 2, 3, 1)
        ours = np.asarray(jax.jit(lambda f: clip.preprocess(f, CFG))(np.stack(imgs)))
        assert ours.shape == (2, 224, 224, 3) and ours.dtype == np.float32
        diff = np.abs(ours - ref)
        # Same kernel and pass order as PIL; only fixed-point rounding ties differ by one level.
        assert diff.max() <= 2.01 * LEVEL, (h, w, diff.max() / LEVEL)
        assert np.mean(diff > 0.5 * LEVEL) < 0.03, (h, w)
        cos = np.sum(np.asarray(embed(jnp.asarray(ours))) * np.asarray(embed(jnp.asarray(ref))), -1)
        assert cos.min() >= 0.999, (h, w, cos)


def test_fast_path_and_input_forms():
    frame = np.random.default_rng(0).integers(0, 256, (224, 224, 3)).astype(np.uint8)
    expected = (frame / 255.0 - np.asarray(CLIP_MEAN)) / np.asarray(CLIP_STD)
    out = clip.preprocess(frame, CFG)  # single HWC frame -> batch of one
    assert out.shape == (1, 224, 224, 3)
    np.testing.assert_allclose(out[0], expected, atol=1e-5)
    np.testing.assert_allclose(clip.preprocess(frame / 255.0, CFG)[0], expected, atol=1e-5)
    big = np.random.default_rng(1).integers(0, 256, (2, 300, 400, 3)).astype(np.uint8)
    from_float = jax.jit(lambda f: clip.preprocess(f, CFG))(jnp.asarray(big, jnp.float32) / 255)
    np.testing.assert_allclose(from_float, clip.preprocess(big, CFG), atol=1.51 * LEVEL)
    batched = jax.vmap(lambda f: clip.preprocess(f, CFG))(big[:, None])
    np.testing.assert_allclose(batched[:, 0], clip.preprocess(big, CFG), atol=1e-5)


def test_bad_frames():
    with pytest.raises(ValueError, match=r"\[B, H, W, 3\].*\(2, 3, 64, 64\)"):
        clip.preprocess(np.zeros((2, 3, 64, 64), np.uint8), CFG)
    with pytest.raises(ValueError, match="NHWC"):
        clip.preprocess(np.zeros((64, 64), np.uint8), CFG)
    with pytest.raises(TypeError, match="uint8 frames or floats"):
        clip.preprocess(np.zeros((1, 64, 64, 3), np.int32), CFG)
