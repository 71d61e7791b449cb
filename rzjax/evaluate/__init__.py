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

from rzjax import quiet_imports

with quiet_imports.quiet():  # brax imports mujoco.mjx, which prints optional-backend notices
    from brax.envs.wrappers import training as brax_training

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


def evaluate_policy(loaded: Any, episodes: int, seed: int | None = None) -> dict[str, float]:
    """Summary (means and stds) of ``episodes`` evaluation episodes of a ``LoadedPolicy``.

    ``seed`` picks the episodes' key, ``PRNGKey(FINAL_EVAL_KEY_OFFSET + seed)``; the default,
    the run's own seed, gives the episodes of its final evaluation.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes={episodes!r} must be an int >= 1")
    seed = loaded.config.seed if seed is None else seed
    length = int(getattr(loaded.env, "episode_length", 50))
    run = make_evaluator(loaded.env, loaded.make_policy, episodes, length)
    stats = summarize(run(loaded.params, jax.random.PRNGKey(FINAL_EVAL_KEY_OFFSET + seed)))
    return {**stats, "eval_envs": episodes}
