"""Reward-Zero potentials and shaping against hand-computed values."""

import jax.numpy as jnp
import numpy as np
import pytest

from rzjax.reward import RewardZeroConfig
from rzjax.reward.potentials import clip_direct_potential, ensemble_embedding, vlmrm_potential
from rzjax.reward.shaping import activation, combine_rewards, completion_reward, is_invocation_step

HAND = dict(beta=0.1, tau=0.7, k=10.0)  # what the expected numbers below are worked out for


def test_completion_reward_difference_mode():
    r, act = completion_reward(jnp.array([0.8]), jnp.array([0.6]), r_base="difference", **HAND)
    # sigma(10 * 0.1) = 0.7310586; R = 0.2 + 0.1 * 0.7310586 * 1.2
    np.testing.assert_allclose(act, [0.7310586], rtol=1e-6)
    np.testing.assert_allclose(r, [0.28772703], rtol=1e-6)


def test_completion_reward_potential_mode():
    r, _ = completion_reward(jnp.array([0.8]), jnp.array([0.6]), r_base="potential", **HAND)
    np.testing.assert_allclose(r, [0.88772703], rtol=1e-6)


def test_progress_term_is_clipped_at_zero():
    # Phi fell: max(0, dPhi) = 0, so the bonus is beta * sigma(10 * (0.5 - 0.7)) * 1.
    r, act = completion_reward(jnp.array([0.5]), jnp.array([0.9]), r_base="difference", **HAND)
    np.testing.assert_allclose(act, [0.11920292], rtol=1e-6)
    np.testing.assert_allclose(r, [-0.4 + 0.1 * 0.11920292], rtol=1e-6)


def test_custom_beta_tau_k():
    r, act = completion_reward(0.5, 0.5, r_base="potential", beta=0.5, tau=0.5, k=3.0)
    np.testing.assert_allclose(act, 0.5)
    np.testing.assert_allclose(r, 0.5 + 0.5 * 0.5)


def test_activation_matches_sigmoid():
    phi = jnp.linspace(-1, 1, 7)
    want = 1 / (1 + np.exp(-10 * (np.asarray(phi) - 0.7)))
    np.testing.assert_allclose(activation(phi, 0.7, 10.0), want, rtol=1e-6)


def test_combine_modes():
    one, half = jnp.array([1.0]), jnp.array([0.5])
    np.testing.assert_allclose(combine_rewards(one, half, mode="dense+zero", weight=2.0), [2.0])
    np.testing.assert_allclose(combine_rewards(one, half, mode="zero", weight=2.0), [0.5])
    with pytest.raises(ValueError, match="mode='bogus'; valid: zero, dense\\+zero"):
        combine_rewards(1.0, 1.0, mode="bogus", weight=1.0)


def test_pure_functions_take_every_setting_from_the_config():
    """Reward-Zero's defaults live in RewardZeroConfig alone: no shaping or potential function
    carries a default of its own for a config field (a caller passes the config's value)."""
    import inspect

    from rzjax.reward import potentials, shaping

    fields = set(RewardZeroConfig.__dataclass_fields__) | {"span"}
    funcs = [shaping.activation, shaping.threshold, shaping.completion_reward,
             shaping.combine_rewards, potentials.clip_direct_potential,
             potentials.vlmrm_potential]
    for fn in funcs:
        params = inspect.signature(fn).parameters.values()
        assert {p.name for p in params} & fields, fn.__name__  # it takes a config value
        for p in params:
            assert p.default is inspect.Parameter.empty, f"{fn.__name__}({p.name}={p.default})"


def test_invocation_steps():
    steps = jnp.arange(1, 8)
    np.testing.assert_array_equal(is_invocation_step(steps, 3),
                                  [False, False, True, False, False, True, False])


def test_clip_direct_potential():
    img = jnp.array([[1.0, 0.0]])
    goal = jnp.array([0.6, 0.8])
    s0 = jnp.array([[0.0, 1.0]])
    np.testing.assert_allclose(clip_direct_potential(img, goal, s0, 0.7), [0.42], rtol=1e-6)
    # at s0 itself: 0.7 * cos(s0, g) - 0.3
    np.testing.assert_allclose(clip_direct_potential(s0, goal, s0, 0.7), [0.7 * 0.8 - 0.3],
                               rtol=1e-6)
    # alpha = 1 is plain goal similarity
    np.testing.assert_allclose(clip_direct_potential(img, goal, s0, 1.0), [0.6], rtol=1e-6)


def test_vlmrm_projection():
    x = jnp.array([[1.0, 0.0, 0.0]])
    g = jnp.array([[0.0, 1.0, 0.0]])
    b = jnp.array([[0.0, 0.0, 1.0]])
    # alpha = 1: only the goal-baseline direction: proj = [0, -0.5, 0.5], R = 1 - 0.25
    np.testing.assert_allclose(vlmrm_potential(x, g, b, 1.0), [0.75], rtol=1e-6)
    # alpha = 0 with one prompt: plain cosine
    x2 = jnp.array([[0.6, 0.8, 0.0]])
    np.testing.assert_allclose(vlmrm_potential(x2, g, b, 0.0), [0.8], rtol=1e-6)


def test_prompt_ensemble_is_renormalised_mean():
    e = ensemble_embedding(jnp.array([[1.0, 0.0], [0.0, 2.0]]))
    np.testing.assert_allclose(e, [2**-0.5, 2**-0.5], rtol=1e-6)


def test_config_validation():
    with pytest.raises(ValueError, match="interval"):
        RewardZeroConfig(interval=0)
    with pytest.raises(ValueError, match="baseline"):
        RewardZeroConfig(potential="vlmrm")
    with pytest.raises(ValueError, match="potential"):
        RewardZeroConfig(potential="nope")
    assert RewardZeroConfig().beta == 0.1 and RewardZeroConfig().tau == 0.7
    with pytest.raises(ValueError, match="clip_attention"):
        RewardZeroConfig(clip_attention="flash")


def test_clip_attention_reaches_the_embedder():
    from rzjax import clip as rzclip
    from rzjax.clip.layers import ATTENTION_IMPLS
    from rzjax.reward.config import CLIP_ATTENTION
    from rzjax.reward.embedder import as_embedder

    assert CLIP_ATTENTION is ATTENTION_IMPLS  # one tuple, written in rzjax.clip.config
    loaded = rzclip.tiny_random(0)
    frames = (np.arange(2 * 32 * 32 * 3) % 251).reshape(2, 32, 32, 3).astype(np.uint8)
    ref = as_embedder(loaded, jnp.float32, "xla").embed_images(frames)
    fused = as_embedder(loaded, jnp.float32, "pallas").embed_images(frames)  # interpreter on CPU
    assert as_embedder(loaded, jnp.float32, "pallas")._attention == "pallas"
    np.testing.assert_allclose(np.asarray(fused), np.asarray(ref), atol=1e-5)
