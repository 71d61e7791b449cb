"""Policy evaluation as ManiSkill reports it: success_once, success_at_end, return.

ManiSkill evaluates with ``ignore_terminations`` (no partial resets): every eval env runs the
full episode length, ``success_once`` is whether ``success`` was ever 1, ``success_at_end``
whether it is 1 at the last step, and ``return`` the sum of the env's (dense) reward.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.wrappers import training as brax_training


def episode_stats(success: jnp.ndarray, reward: jnp.ndarray) -> dict[str, jnp.ndarray]:
    """Per-episode stats from per-step arrays ``[T, N]``: success_once, success_at_end, return."""
    success = jnp.asarray(success) > 0.5
    return {
        "success_once": jnp.any(success, axis=0).astype(jnp.float32),
        "success_at_end": success[-1].astype(jnp.float32),
        "return": jnp.sum(reward, axis=0),
    }


def make_evaluator(
    env: Any, make_policy: Callable, num_envs: int, episode_length: int
) -> Callable[[Any, jax.Array], dict[str, jnp.ndarray]]:
    """A jitted ``(params, key) -> per-episode stats [num_envs]`` for a Brax PPO policy."""
    venv = brax_training.VmapWrapper(env)

    def run(params, key):
        policy = make_policy(params, deterministic=True)
        key_reset, key_act = jax.random.split(key)
        state = venv.reset(jax.random.split(key_reset, num_envs))

        def body(carry, _):
            state, k = carry
            k, k_act = jax.random.split(k)
            action, _ = policy(state.obs, k_act)
            state = venv.step(state, action)
            return (state, k), (state.metrics["success"], state.reward)

        _, (success, reward) = jax.lax.scan(body, (state, key_act), None, length=episode_length)
        return episode_stats(success, reward)

    return jax.jit(run)


def summarize(stats: dict[str, Any]) -> dict[str, float]:
    """Means and standard deviations over episodes (host floats)."""
    out = {}
    for k, v in stats.items():
        v = np.asarray(v, np.float64)
        out[k] = float(v.mean())
        out[f"{k}_std"] = float(v.std())
    return out
