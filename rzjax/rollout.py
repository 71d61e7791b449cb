"""Whole episodes of a policy, as ManiSkill evaluates them: the one rollout loop of rzjax.

``policy_rollout`` runs the deterministic policy on fresh envs for the full episode length with
no resets (ManiSkill's ``ignore_terminations``); the evaluator (``rzjax.evaluate``) records
success and reward from it, the videos (``rzjax.videos``) frames too. ``episode_length(env)``
is how long such an episode is: the env's own ``episode_length`` (every env of
``rzjax.tasks`` reads it from its config), never a guess.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable
from typing import Any

from rzjax.validate import ConfigError

__all__ = ["episode_length", "policy_rollout"]


def episode_length(env: Any) -> int:
    """``env.episode_length`` (control steps per episode); a ConfigError says what to add if
    the env has none, or if it is not an int >= 1."""
    value = getattr(env, "episode_length", None)
    if value is None:
        raise ConfigError(
            f"{type(env).__name__} has no episode_length: give the env an `episode_length` "
            "attribute or property (control steps per episode, an int >= 1), as every "
            "rzjax.tasks env has from its config")
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ConfigError(f"{type(env).__name__}.episode_length={value!r}: must be an int >= 1")
    return int(value)


def policy_rollout(env: Any, make_policy: Callable, num_envs: int, length: int,
                   record: Callable[[Any], Any]) -> Callable[[Any, Any], tuple[Any, Any]]:
    """A pure ``(params, key) -> (reset states, record(state) of every step, stacked [T])``:
    the deterministic policy of ``make_policy(params)`` on ``num_envs`` envs for ``length``
    steps from fresh initial states, with no resets (jit it, or call it inside a jitted fn)."""
    import jax

    from rzjax import quiet_imports

    with quiet_imports.quiet():  # mujoco.mjx's import notices (via brax)
        from brax.envs.wrappers import training as brax_training

    venv = brax_training.VmapWrapper(env)

    def run(params, key):
        policy = make_policy(params, deterministic=True)
        key_reset, key_act = jax.random.split(key)
        first = venv.reset(jax.random.split(key_reset, num_envs))

        def body(carry, _):
            state, k = carry
            k, k_act = jax.random.split(k)
            action, _ = policy(state.obs, k_act)
            state = venv.step(state, action)
            return (state, k), record(state)

        _, records = jax.lax.scan(body, (first, key_act), None, length=length)
        return first, records

    return run
