"""rzjax.clip model: exact parity with transformers CLIPModel, dtypes, jit/vmap, bad input."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from clip_fixtures import hf_reference, hf_state_dict, random_hf_model, random_tokens

import rzjax.clip as clip
from rzjax.clip.checkpoint import state_dict_to_params

pytest.importorskip("transformers")


def _ours(params, cfg, px, tok, dtype, **kw):
    img = jax.jit(lambda p, x: clip.encode_image(p, x, cfg, dtype, **kw))(params, px)
    txt = jax.jit(lambda p, t: clip.encode_text(p, t, cfg, dtype, **kw))(params, tok)
    return np.asarray(img), np.asarray(txt), np.asarray(clip.logits(params, img, txt))


def _check_parity(model, cfg, n_img=3, n_txt=4):
    params = state_dict_to_params(hf_state_dict(model), cfg)
    px = np.random.default_rng(1).normal(size=(n_img, cfg.image_size, cfg.image_size, 3))
    px = px.astype(np.float32)
    tok = random_tokens(n_txt, seed=2, context_length=cfg.context_length)
    ref_img, ref_txt, ref_logits = hf_reference(model, px, tok)
    img, txt, lg = _ours(params, cfg, px, tok, jnp.float32)
    np.testing.assert_allclose(img, ref_img, atol=1e-4, rtol=0)
    np.testing.assert_allclose(txt, ref_txt, atol=1e-4, rtol=0)
    np.testing.assert_allclose(lg, ref_logits, atol=1e-4, rtol=0)
    img16, txt16, _ = _ours(params, cfg, px, tok, jnp.bfloat16)
    assert img16.dtype == np.float32 and txt16.dtype == np.float32
    assert np.min(np.sum(img16 * ref_img, -1)) >= 0.999
    assert np.min(np.sum(txt16 * ref_txt, -1)) >= 0.999
    return params


@pytest.fixture(scope="module")
def tiny_hf():
    cfg = clip.get_config("tiny")
    return cfg, random_hf_model(cfg, seed=0)


def test_parity_tiny(tiny_hf):
    cfg, model = tiny_hf
    _check_parity(model, cfg)


def test_parity_tiny_gelu():
    cfg = clip.get_config("tiny", activation="gelu")
    _check_parity(random_hf_model(cfg, seed=3), cfg, n_img=2, n_txt=2)


@pytest.mark.slow
def test_parity_vit_b32():
    """Full ViT-B/32 architecture (random weights, built once)."""
    cfg = clip.get_config("ViT-B-32")
    _check_parity(random_hf_model(cfg, seed=0), cfg, n_img=2, n_txt=2)


def test_unrolled_and_scanned_agree():
    cfg = clip.get_config("tiny")
    params = clip.init_params(cfg, jax.random.PRNGKey(0))
    px = jax.random.normal(jax.random.PRNGKey(1), (2, 32, 32, 3))
    a = jax.jit(lambda p, x: clip.encode_image(p, x, cfg))(params, px)
    b = jax.jit(lambda p, x: clip.encode_image(p, x, cfg, unroll=True))(params, px)
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_jit_vmap_and_norms():
    loaded = clip.tiny_random(seed=1)
    params, cfg, tok = loaded
    frames = jax.random.randint(jax.random.PRNGKey(0), (3, 2, 40, 48, 3), 0, 256).astype(jnp.uint8)
    per_batch = jax.jit(jax.vmap(lambda f: clip.embed_frames(params, f, cfg)))(frames)
    flat = jax.jit(lambda p, f: clip.embed_frames(p, f, cfg))(params, frames.reshape(6, 40, 48, 3))
    assert per_batch.shape == (3, 2, cfg.embed_dim) and per_batch.dtype == jnp.float32
    np.testing.assert_allclose(per_batch.reshape(6, -1), flat, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(flat, axis=-1), 1.0, atol=1e-5)
    ids = jnp.asarray(tok(["a photo of a cat", "a dog"]))
    txt = jax.jit(jax.vmap(lambda t: clip.encode_text(params, t[None], cfg)[0]))(ids)
    np.testing.assert_allclose(txt, jax.jit(lambda p, t: clip.encode_text(p, t, cfg))(params, ids),
                               atol=1e-5)
    lg = clip.logits(params, flat, txt)
    assert lg.shape == (6, 2)
    np.testing.assert_allclose(lg, np.exp(params["logit_scale"]) * flat @ txt.T, atol=1e-4)


def test_bad_inputs():
    params, cfg, _ = clip.tiny_random()
    with pytest.raises(ValueError, match=r"\[B, 32, 32, 3\].*\(2, 16, 16, 3\)"):
        clip.encode_image(params, jnp.zeros((2, 16, 16, 3)), cfg)
    with pytest.raises(ValueError, match="NHWC"):
        clip.encode_image(params, jnp.zeros((2, 3, 32, 32)), cfg)
    with pytest.raises(TypeError, match="uint8.*preprocess"):
        clip.encode_image(params, jnp.zeros((2, 32, 32, 3), jnp.uint8), cfg)
    with pytest.raises(ValueError, match=r"\[N, 77\]"):
        clip.encode_text(params, jnp.zeros((2, 70), jnp.int32), cfg)
    with pytest.raises(TypeError, match="integer"):
        clip.encode_text(params, jnp.zeros((2, 77)), cfg)
    with pytest.raises(ValueError, match="attention impl"):
        clip.encode_image(params, jnp.zeros((1, 32, 32, 3)), cfg, attention="flash")
    with pytest.raises(ValueError, match=r"valid names: \['ViT-B-32', 'ViT-B-16', 'ViT-L-14'"):
        clip.get_config("ViT-H-14")
    with pytest.raises(ValueError, match="activation"):
        clip.get_config("tiny", activation="relu")


def test_configs_and_labels():
    b32, b16, l14 = (clip.get_config(n) for n in ("ViT-B-32", "ViT-B-16", "ViT-L-14"))
    assert (b32.vision_tokens, b16.vision_tokens, l14.vision_tokens) == (50, 197, 257)
    assert round(clip.image_flops(b32) / 1e9, 2) == 8.82
    assert round(clip.image_flops(b16) / 1e9, 2) == 35.13
    assert round(clip.image_flops(l14) / 1e9, 2) == 162.03
    assert round(clip.text_flops(b32) / 1e9, 2) == 5.96
    shapes = jax.eval_shape(lambda: clip.init_params(b32, jax.random.PRNGKey(0)))
    n = sum(int(np.prod(x.shape)) for x in jax.tree_util.tree_leaves(shapes))
    assert round(n / 1e6, 2) == 151.28
    tiny = clip.tiny_random()
    assert tiny.config.random_fixture
    assert "tiny-random (RANDOM WEIGHTS, test fixture, not CLIP)" in clip.describe(tiny.config)
    assert tiny.config.label == clip.describe(tiny.config)
    assert "RANDOM" not in clip.describe(b32)
    random_b32 = clip.describe(dataclasses.replace(b32, random_fixture=True))
    assert "ViT-B-32" in random_b32 and "RANDOM WEIGHTS" in random_b32 and "not CLIP" in random_b32
    assert hash(b32) == hash(dataclasses.replace(b32))  # usable as a static jit argument
    assert clip.CLIPConfig.from_dict(b32.to_dict()) == b32
    with pytest.raises(ValueError, match="unknown CLIPConfig keys"):
        clip.CLIPConfig.from_dict({**b32.to_dict(), "width": 1})


def test_attention_auto_resolves_per_backend():
    from rzjax.clip.layers import resolve_attention

    gpu = jax.default_backend() == "gpu"
    assert resolve_attention("auto", jnp.bfloat16, 50) == ("pallas" if gpu else "xla")
    assert resolve_attention("auto", jnp.bfloat16, 256) == ("pallas" if gpu else "xla")
    # ViT-L/14 at 224 px has 257 tokens: beyond the fused kernel's on-chip score tile
    assert resolve_attention("auto", jnp.bfloat16, 257) == ("cudnn" if gpu else "xla")
    assert resolve_attention("auto", jnp.bfloat16) == ("cudnn" if gpu else "xla")
    assert resolve_attention("auto", jnp.float32, 50) == "xla"
    assert resolve_attention("xla", jnp.bfloat16, 50) == "xla"
    with pytest.raises(ValueError, match="unknown attention impl"):
        resolve_attention("flash", jnp.bfloat16, 50)


@pytest.mark.gpu
@pytest.mark.skipif(jax.default_backend() != "gpu", reason="cuDNN flash attention needs a GPU")
def test_cudnn_attention_matches_xla_on_gpu():
    cfg = clip.get_config("ViT-B-32")
    params = clip.init_params(cfg, jax.random.PRNGKey(0))
    px = jax.random.normal(jax.random.PRNGKey(1), (16, 224, 224, 3))
    tok = jnp.asarray(random_tokens(16, seed=3))
    ref_img = clip.encode_image(params, px, cfg, jnp.float32, attention="xla")
    ref_txt = clip.encode_text(params, tok, cfg, jnp.float32, attention="xla")
    for impl in ("cudnn", "xla"):
        img = jax.jit(lambda p, x, i=impl: clip.encode_image(p, x, cfg, jnp.bfloat16,
                                                             attention=i))(params, px)
        txt = jax.jit(lambda p, t, i=impl: clip.encode_text(p, t, cfg, jnp.bfloat16,
                                                            attention=i))(params, tok)
        assert float(jnp.min(jnp.sum(img * ref_img, -1))) >= 0.999, impl
        assert float(jnp.min(jnp.sum(txt * ref_txt, -1))) >= 0.999, impl
