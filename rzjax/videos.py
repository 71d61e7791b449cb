"""Rollout videos of a policy, drawn by the in-graph renderer that feeds the reward.

``make_rollout(env, make_policy, render, episodes)`` is one jitted ``(params, key) -> Rollout``:
``episodes`` envs from fresh initial states, each the full episode length (no resets: the
evaluator's loop, ``rzjax.rollout.policy_rollout``), rendered frame by frame inside it.
``video_frames`` sets the episodes side by side, each framed by a thin border that turns green
at the steps where the task reports success (outside the rendered pixels, which stay as the
reward saw them), and ``rzjax.render.write_video`` writes the MP4 through ``rzjax.atomic``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

__all__ = ["DEFAULT_SIZE", "Rollout", "frame_settings", "make_rollout", "reward_render_fn",
           "video_fps", "video_frames"]

DEFAULT_SIZE = 224  # CLIP ViT's input size: what the reward sees unless configured otherwise
_BORDER = 2
_GREY = np.array([64, 64, 64], np.uint8)
_GREEN = np.array([40, 200, 60], np.uint8)


class Rollout(NamedTuple):
    """Frames ``uint8[T + 1, E, H, W, 3]`` (the reset frame first), per-step ``success`` and
    ``reward`` ``[T, E]``."""

    frames: Any
    success: Any
    reward: Any


def frame_settings(reward: Any, size: int | None = None) -> tuple[int, bool]:
    """(frame side, shadows) of a run's video: ``size``, else the reward's resolution, else
    ``DEFAULT_SIZE``; shadows as the reward renders them (on for a dense run)."""
    side = size or (reward.resolution if reward is not None else None) or DEFAULT_SIZE
    return side, reward.shadows if reward is not None else True


def reward_render_fn(env: Any, size: int, shadows: bool = True) -> Callable:
    """The one-env renderer the reward uses (``env.render_fn``), at ``size`` x ``size``."""
    from rzjax.reward.reward_zero import resolve_render_fn

    return resolve_render_fn(env, None, None, size, shadows)


def video_fps(env: Any, default: int = 20) -> int:
    """Frames per second of real time: one frame per control step (``env.dt``)."""
    dt = getattr(env, "dt", None)
    try:
        return max(1, round(1.0 / float(dt)))
    except (TypeError, ValueError, ZeroDivisionError):
        return default


def make_rollout(env: Any, make_policy: Callable, render: Callable, episodes: int,
                 episode_length: int | None = None) -> Callable[[Any, Any], Rollout]:
    """A jitted ``(params, key) -> Rollout`` of the deterministic policy over ``episodes``
    (``episode_length`` steps; None: the env's own, ``rzjax.rollout.episode_length``)."""
    import jax

    from rzjax import rollout

    draw = jax.vmap(render)
    length = episode_length or rollout.episode_length(env)
    steps = rollout.policy_rollout(
        env, make_policy, episodes, length,
        lambda state: (draw(state.pipeline_state), state.metrics["success"], state.reward))

    def run(params, key):
        first, (frames, success, reward) = steps(params, key)
        return Rollout(jax.numpy.concatenate([draw(first.pipeline_state)[None], frames]),
                       success, reward)

    return jax.jit(run)


def video_frames(rollout: Rollout) -> np.ndarray:
    """``uint8[T + 1, H + 4, E * (W + 4), 3]``: the episodes side by side, each in a border
    that is green where the episode's task reports success."""
    frames = np.asarray(rollout.frames)
    success = np.asarray(rollout.success) > 0.5
    success = np.concatenate([np.zeros_like(success[:1]), success])  # reset frame: not yet
    t, e, h, w, _ = frames.shape
    b = _BORDER
    out = np.empty((t, e, h + 2 * b, w + 2 * b, 3), np.uint8)
    out[:] = np.where(success[..., None, None, None], _GREEN, _GREY)
    out[:, :, b:b + h, b:b + w] = frames
    return out.transpose(0, 2, 1, 3, 4).reshape(t, h + 2 * b, e * (w + 2 * b), 3)
