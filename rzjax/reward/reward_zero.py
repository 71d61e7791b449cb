"""``RewardZero``: the Reward-Zero reward built once, and the Brax wrapping it gives PPO.

All host work happens once in ``RewardZero.create``: the embedder, the goal text embeddings,
the render function and the config become one immutable value. The in-graph wrapper
(``rzjax.reward.wrapper.RewardZeroEnv``) only reads it, so one value serves the training and
evaluation envs, several ``ppo.train`` calls and every device.

Evaluation stays on the env's own reward: Brax's ``ppo.train`` wraps its eval env with the same
``wrap_env_fn`` as the training env. ``ppo_kwargs`` therefore hands Brax an ``eval_env`` marked
``UnshapedEval``, and ``wrap_env_fn`` gives a marked env Brax's plain stack (no rendering, no
CLIP, the env's reward) while shaping every other env::

    rz = RewardZero.create(env, clip=rzjax.clip.load())  # ViT-B/32, rzjax.clip.DEFAULT_MODEL
    ppo.train(env, **rz.ppo_kwargs(env), num_timesteps=..., episode_length=...)
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, Wrapper

from rzjax.reward import potentials as pot
from rzjax.reward.config import RewardZeroConfig, describe
from rzjax.reward.embedder import Embedder, as_embedder, resolve_dtype
from rzjax.reward.wrapper import RewardZeroEnv, training_stack
from rzjax.validate import ConfigError, is_sentence


class TextEmbeddings(NamedTuple):
    """Host-computed text embeddings (constants of the graph)."""

    goal_embs: np.ndarray  # [N, D] one per goal prompt
    goal: np.ndarray  # [D] ensemble (renormalised mean)
    baseline_embs: np.ndarray | None  # [M, D] VLM-RM baseline prompts


def goal_sentences(goal: str | Sequence[str] | None, env: Any = None) -> tuple[str, ...]:
    """Normalise ``goal`` (a sentence, a prompt ensemble, or None = ``env.goal``)."""
    if goal is None:
        goal = getattr(env, "goal", None) if env is not None else None
        if not goal:
            raise ValueError("no goal given and the env has no `goal` sentence; pass goal=")
    sentences = (goal,) if isinstance(goal, str) else \
        tuple(goal) if isinstance(goal, list | tuple) else None
    if not sentences or not all(is_sentence(s) for s in sentences):
        raise ConfigError(f"goal={goal!r}: must be a sentence or a list of sentences, each with "
                          "at least one visible character")
    return sentences


def embed_text_once(
    embedder: Embedder, goal: Sequence[str], baseline_prompts: Sequence[str] = ()
) -> TextEmbeddings:
    """Host: encode the goal prompts (and VLM-RM baselines) once."""
    goal_embs = np.asarray(embedder.embed_text(list(goal)), np.float32)
    ens = np.asarray(pot.ensemble_embedding(jnp.asarray(goal_embs)), np.float32)
    base = None
    if baseline_prompts:
        base = np.asarray(embedder.embed_text(list(baseline_prompts)), np.float32)
    return TextEmbeddings(goal_embs, ens, base)


def _takes_options(fn: Callable) -> bool:
    """Whether ``fn`` accepts an ``options=`` keyword (read from its signature, never called)."""
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):  # builtins without a signature: assume the plain protocol
        return False
    named = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    return any((p.name == "options" and p.kind in named) or p.kind == p.VAR_KEYWORD
               for p in params)


def resolve_render_fn(env: Any, render_fn: Callable | None, camera: Any, resolution: int,
                      shadows: bool) -> Callable:
    """The pure one-env renderer the reward uses, from the first source that is given.

    In order: ``render_fn``; ``camera`` of ``env.mj_model``; the env's
    ``render_fn(resolution, resolution)`` method, passed ``options=`` only when shadows are off
    (whether it takes them is read from its signature: an error raised inside it propagates).
    """
    if render_fn is not None:
        return render_fn
    if camera is not None and hasattr(env, "mj_model"):
        from rzjax import render as rzr  # local: only needed when a camera is named

        opts = rzr.RenderOptions(shadows=shadows)
        scene = rzr.build_scene(env.mj_model, opts)
        return lambda data: rzr.render(scene, data, camera, resolution, resolution, opts)
    maker = getattr(env, "render_fn", None)
    if callable(maker):
        if shadows:
            return maker(resolution, resolution)
        if not _takes_options(maker):
            raise ValueError(
                "RewardZeroConfig(shadows=False) needs env.render_fn(height, width, options=...) "
                f"or an explicit render_fn; {type(env).__name__}.render_fn takes no options")
        from rzjax import render as rzr

        return maker(resolution, resolution, options=rzr.RenderOptions(shadows=False))
    raise ValueError(
        "RewardZero needs frames: pass render_fn(physics_state) -> uint8[H, W, 3], or use an "
        "env with a render_fn(height, width) method, or name a camera of env.mj_model"
    )


def _check_inputs(config: Any, *, has_clip: bool, caption_fn: Any, progress_fn: Any) -> None:
    """The one place that says which pieces a configuration needs."""
    if not isinstance(config, RewardZeroConfig):
        raise TypeError(f"config must be a RewardZeroConfig, got {type(config).__name__}")
    if not config.uses_clip:
        if not callable(progress_fn):
            raise ValueError('potential="oracle" needs an env with a progress(state) method')
        return
    if not has_clip:
        raise ValueError(f"potential={config.potential!r} needs a CLIP model (clip=...)")
    if config.potential == "caption" and caption_fn is None:
        raise ValueError('potential="caption" needs caption_fn(frames) -> int32[B, 77] tokens')


class UnshapedEval(Wrapper):
    """Marks Brax's eval env: ``RewardZero.wrap_env_fn`` gives it the plain, unshaped stack.

    Transparent otherwise (a Brax ``Wrapper`` that forwards everything), so any other
    ``wrap_env_fn``, or none, sees the env it wraps.
    """


@dataclasses.dataclass(frozen=True, eq=False)
class RewardZero:
    """The Reward-Zero reward: config, embedder, goal embeddings, renderer (or progress).

    Build it with ``RewardZero.create``; it is immutable and holds no per-run state, so one value
    can wrap any number of envs and ``ppo.train`` calls. ``embedder``, ``text`` and ``render_fn``
    are None for the oracle potential, which reads ``progress_fn`` (the env's ``progress``).
    """

    config: RewardZeroConfig
    embedder: Embedder | None = None
    text: TextEmbeddings | None = None
    render_fn: Callable | None = None
    caption_fn: Callable | None = None
    progress_fn: Callable | None = None

    def __post_init__(self):
        _check_inputs(self.config, has_clip=self.embedder is not None,
                      caption_fn=self.caption_fn, progress_fn=self.progress_fn)
        if self.config.uses_clip and (self.text is None or self.render_fn is None):
            raise ValueError("a CLIP potential needs text embeddings and a render_fn; "
                             "build the value with RewardZero.create")
        if self.config.tau_mode == "relative" and self.config.tau_span is None:
            raise ValueError("tau_mode='relative' needs tau_span (Phi(goal) - Phi(s0)); "
                             "RewardZero.create fills it in (see rzjax.reward.calibration)")

    @classmethod
    def create(
        cls,
        env: Any,
        *,
        clip: Any = None,
        config: RewardZeroConfig = RewardZeroConfig(),
        goal: str | Sequence[str] | None = None,
        render_fn: Callable | None = None,
        camera: Any = None,
        caption_fn: Callable | None = None,
        text_embeddings: TextEmbeddings | None = None,
        reference: tuple[Any, Any] | None = None,
    ) -> RewardZero:
        """Host work, once: the embedder, the goal embeddings and the render function.

        ``env`` is the (unbatched) env whose reward is shaped: it supplies ``goal``,
        ``render_fn(height, width)``, ``mj_model`` (for ``camera=``) and, for the oracle
        potential, ``progress(state)``. ``clip`` is a ``LoadedCLIP`` or an ``Embedder``;
        ``text_embeddings`` (from ``embed_text_once``) skips encoding the goal again.
        ``reference`` = (start states, goal states), batched physics states of reference
        episodes: with ``tau_mode="relative"`` and no ``tau_span`` a CLIP potential's span is
        measured from them (``calibration.measure_span``); the oracle's is its own
        ``oracle_goal - oracle_start``. The returned value's config carries the span used.
        """
        progress = getattr(env, "progress", None)
        _check_inputs(config, has_clip=clip is not None, caption_fn=caption_fn,
                      progress_fn=progress)
        if goal is not None:
            goal = goal_sentences(goal)  # checked where it enters, whatever the potential
        calibrate = config.tau_mode == "relative" and config.tau_span is None
        if not config.uses_clip:
            if calibrate:
                config = dataclasses.replace(config, tau_span=config.oracle_span)
            return cls(config, progress_fn=progress)
        if calibrate and reference is None:
            raise ValueError(
                f"tau_mode='relative' with potential={config.potential!r} needs the potential's "
                "rise from start to goal: set tau_span, or pass reference=(start_states, "
                "goal_states) to measure it (rzjax tasks: "
                "rzjax.completion.episodes.reference_states)")
        embedder = as_embedder(clip, resolve_dtype(config.clip_dtype), config.clip_attention)
        resolution = config.resolution or int(embedder.image_size)
        render = resolve_render_fn(env, render_fn, camera, resolution, config.shadows)
        text = text_embeddings
        if text is None:
            text = embed_text_once(embedder, goal_sentences(goal, env), config.baseline_prompts)
        if calibrate:
            from rzjax.reward.calibration import measure_span

            # A value with any span builds the renderer and embedder the measurement uses.
            probe = cls(dataclasses.replace(config, tau_span=1.0), embedder, text, render,
                        caption_fn)
            config = dataclasses.replace(config, tau_span=measure_span(probe, *reference))
        return cls(config, embedder, text, render, caption_fn)

    @property
    def model_name(self) -> str:
        """The reward model's log label (``rzjax.reward.describe``)."""
        return describe(self.config, None if self.embedder is None else self.embedder.name)

    def wrap(self, env: Env) -> RewardZeroEnv:
        """The Reward-Zero wrapper over a *batched* env (after Brax's VmapWrapper)."""
        return RewardZeroEnv(env, self)

    def wrap_for_training(self, env: Env, episode_length: int = 1000, action_repeat: int = 1,
                          randomization_fn: Callable | None = None) -> Wrapper:
        """Vmap -> Episode -> RewardZero -> AutoReset over an unbatched env (always shaped)."""
        return training_stack(env, episode_length, action_repeat, randomization_fn, self)

    def wrap_env_fn(self) -> Callable[..., Wrapper]:
        """A ``wrap_env_fn`` for ``ppo.train`` that shapes every env not marked ``UnshapedEval``.

        A marked env gets Brax's plain stack (Vmap -> Episode -> AutoReset): the env's own
        reward, no rendering, no CLIP. The choice depends only on the env passed in, so the
        function can be called any number of times, by any number of ``ppo.train`` runs.
        Brax 0.14.2's ``ppo.train`` needs ``jax.device_put_replicated``, which JAX >= 0.10
        removed: this restores it (``rzjax.brax_compat.install``, idempotent).
        """
        from rzjax import brax_compat

        brax_compat.install()

        def wrap_env_fn(env, episode_length=1000, action_repeat=1, randomization_fn=None):
            if isinstance(env, UnshapedEval):
                return training_stack(env.env, episode_length, action_repeat, randomization_fn)
            return self.wrap_for_training(env, episode_length, action_repeat, randomization_fn)

        return wrap_env_fn

    def ppo_kwargs(self, env: Env, *, shape_eval: bool = False) -> dict[str, Any]:
        """``wrap_env_fn`` and ``eval_env`` for ``ppo.train(env, **rz.ppo_kwargs(env), ...)``.

        Brax wraps its eval env (by default the training env) with the same ``wrap_env_fn``;
        passing it marked ``UnshapedEval`` keeps evaluation on the env's own reward.
        ``shape_eval=True`` evaluates the shaped reward instead.
        """
        if isinstance(env, UnshapedEval):
            env = env.env
        return {"wrap_env_fn": self.wrap_env_fn(),
                "eval_env": env if shape_eval else UnshapedEval(env)}
