"""Reward-Zero shaping: progress-aware activation and the completion-sense reward."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def activation(phi: jnp.ndarray, tau: float = 0.7, k: float = 10.0) -> jnp.ndarray:
    """Progress-aware activation sigma(k (Phi - tau))."""
    return jax.nn.sigmoid(k * (jnp.asarray(phi, jnp.float32) - tau))


def completion_reward(
    phi: jnp.ndarray,
    phi_prev: jnp.ndarray,
    *,
    r_base: str = "difference",
    beta: float = 0.1,
    tau: float = 0.7,
    k: float = 10.0,
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """R = r_base + beta * sigma(k (Phi - tau)) * (1 + max(0, Phi_t - Phi_{t-1})).

    ``r_base`` is "difference" (Phi_t - Phi_{t-1}) or "potential" (Phi_t). ``beta`` defaults to
    0.1, the value of the paper's experiments and ablation; its method section quotes 0.5.
    Returns ``(R, activation)``.
    """
    phi = jnp.asarray(phi, jnp.float32)
    phi_prev = jnp.asarray(phi_prev, jnp.float32)
    diff = phi - phi_prev
    if r_base == "difference":
        base = diff
    elif r_base == "potential":
        base = phi
    else:
        raise ValueError(f"r_base={r_base!r}; valid: 'difference', 'potential'")
    act = activation(phi, tau, k)
    return base + beta * act * (1.0 + jnp.maximum(diff, 0.0)), act


def combine_rewards(
    r_env: jnp.ndarray, r_zero: jnp.ndarray, *, mode: str = "dense+zero", weight: float = 1.0
) -> jnp.ndarray:
    """r = r_env + w * R ("dense+zero") or R alone ("zero")."""
    if mode == "dense+zero":
        return r_env + weight * r_zero
    if mode == "zero":
        return jnp.broadcast_to(jnp.asarray(r_zero, jnp.float32), jnp.shape(r_env))
    raise ValueError(f"mode={mode!r}; valid: 'dense+zero', 'zero'")


def is_invocation_step(step_count: jnp.ndarray, interval: int) -> jnp.ndarray:
    """Whether global step ``step_count`` (1-based after the increment) recomputes Phi."""
    return jnp.mod(step_count, interval) == 0
