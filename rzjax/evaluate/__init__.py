"""Policy evaluation as ManiSkill reports it: success_once, success_at_end, return.

ManiSkill evaluates with ``ignore_terminations`` (no partial resets): every eval env runs the
full episode length, ``success_once`` is whether ``success`` was ever 1, ``success_at_end``
whether it is 1 at the last step, and ``return`` the sum of the env's (dense) reward.

``evaluate_policy(rzjax.load_policy(run_dir), episodes)`` evaluates a trained run's checkpoint
the same way; ``python -m rzjax.evaluate RUN_DIR`` (``rzjax.evaluate_cli``) also films it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from rzjax.rollout import episode_length, policy_rollout

# Evaluation keys: PRNGKey(offset + the run's seed), so re-evaluating the final parameters with
# the run's episode count reproduces final.json exactly.
EPOCH_EVAL_KEY_OFFSET = 10_000
FINAL_EVAL_KEY_OFFSET = 20_000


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
    rollout = policy_rollout(env, make_policy, num_envs, episode_length,
                             lambda state: (state.metrics["success"], state.reward))

    def run(params, key):
        _, (success, reward) = rollout(params, key)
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


def evaluate_policy(loaded: Any, episodes: int, seed: int | None = None) -> dict[str, float]:
    """Summary (means and stds) of ``episodes`` evaluation episodes of a ``LoadedPolicy``.

    ``seed`` picks the episodes' key, ``PRNGKey(FINAL_EVAL_KEY_OFFSET + seed)``; the default,
    the run's own seed, gives the episodes of its final evaluation.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes={episodes!r} must be an int >= 1")
    seed = loaded.config.seed if seed is None else seed
    run = make_evaluator(loaded.env, loaded.make_policy, episodes, episode_length(loaded.env))
    stats = summarize(run(loaded.params, jax.random.PRNGKey(FINAL_EVAL_KEY_OFFSET + seed)))
    return {**stats, "eval_envs": episodes}
