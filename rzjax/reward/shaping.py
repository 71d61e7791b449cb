"""Reward-Zero shaping: progress-aware activation and the completion-sense reward.

Pure functions of arrays; every setting is an argument with no default of its own: the values
come from ``RewardZeroConfig`` (``rzjax.reward.config``), where each default is written once.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rzjax.reward.config import R_BASES, SHAPING_MODES, TAU_MODES


def activation(phi: jnp.ndarray, tau: float | jnp.ndarray, k: float | jnp.ndarray) -> jnp.ndarray:
    """Progress-aware activation sigma(k (Phi - tau))."""
    return jax.nn.sigmoid(k * (jnp.asarray(phi, jnp.float32) - tau))


def threshold(
    phi0: jnp.ndarray, *, tau_mode: str, tau: float, k: float, span: float | None
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(tau_e, k_e) such that the bonus activation is sigma(k_e (Phi - tau_e)).

    ``tau_mode="absolute"`` (the paper's): ``(tau, k)``, read on Phi itself. ``"relative"``:
    ``tau`` and ``k`` are read on the normalised potential Phi_hat = (Phi - Phi(s0)) / span
    (0 at the episode's start ``phi0``, 1 at the goal reference), so
    sigma(k (Phi_hat - tau)) = sigma((k / span) (Phi - (Phi(s0) + tau * span))):
    tau_e = phi0 + tau * span, k_e = k / span. Two multiply-adds per env, jit/vmap-able.
    """
    phi0 = jnp.asarray(phi0, jnp.float32)
    if tau_mode == "absolute":
        return jnp.full_like(phi0, tau), jnp.full_like(phi0, k)
    if tau_mode != "relative":
        raise ValueError(f"tau_mode={tau_mode!r}; valid: {', '.join(TAU_MODES)}")
    if span is None or not span > 0:
        raise ValueError(f"tau_mode='relative' needs span > 0 (Phi(goal) - Phi(s0)), got {span!r}")
    return phi0 + tau * span, jnp.full_like(phi0, k / span)


def completion_reward(
    phi: jnp.ndarray,
    phi_prev: jnp.ndarray,
    *,
    r_base: str,
    beta: float,
    tau: float | jnp.ndarray,
    k: float | jnp.ndarray,
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """R = r_base + beta * sigma(k (Phi - tau)) * (1 + max(0, Phi_t - Phi_{t-1})).

    ``r_base`` is "difference" (Phi_t - Phi_{t-1}) or "potential" (Phi_t); ``beta`` the bonus
    weight (``RewardZeroConfig.beta``: the paper's experiments use 0.1, its method section
    quotes 0.5). ``tau`` and ``k`` may be per-env arrays (``threshold``). Returns
    ``(R, activation)``.
    """
    phi = jnp.asarray(phi, jnp.float32)
    phi_prev = jnp.asarray(phi_prev, jnp.float32)
    diff = phi - phi_prev
    if r_base == "difference":
        base = diff
    elif r_base == "potential":
        base = phi
    else:
        raise ValueError(f"r_base={r_base!r}; valid: {', '.join(R_BASES)}")
    act = activation(phi, tau, k)
    return base + beta * act * (1.0 + jnp.maximum(diff, 0.0)), act


def combine_rewards(
    r_env: jnp.ndarray, r_zero: jnp.ndarray, *, mode: str, weight: float
) -> jnp.ndarray:
    """r = r_env + w * R ("dense+zero") or R alone ("zero")."""
    if mode == "dense+zero":
        return r_env + weight * r_zero
    if mode == "zero":
        return jnp.broadcast_to(jnp.asarray(r_zero, jnp.float32), jnp.shape(r_env))
    raise ValueError(f"mode={mode!r}; valid: {', '.join(SHAPING_MODES)}")


def is_invocation_step(step_count: jnp.ndarray, interval: int) -> jnp.ndarray:
    """Whether global step ``step_count`` (1-based after the increment) recomputes Phi."""
    return jnp.mod(step_count, interval) == 0
