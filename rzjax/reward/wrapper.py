"""RewardZeroWrapper: Reward-Zero inside a batched Brax env, and the PPO wrapping stack.

The wrapper sits on a *batched* env (after Brax's VmapWrapper) so that the decision to render
and run CLIP is one ``lax.cond`` on a global step counter for the whole batch: a per-env cond
under ``vmap`` would lower to a select and compute both branches. The training stack is
Vmap -> Episode -> RewardZero -> AutoReset (``wrap_for_training``), given to
``brax.training.agents.ppo.train(wrap_env_fn=...)``.

Render protocol for non-rzjax envs: ``state.pipeline_state`` is one env's ``mjx.Data`` (or any
pytree) and ``render_fn(pipeline_state) -> uint8[H, W, 3]`` is pure; the env may instead expose
``render_fn(height, width)`` returning such a function (rzjax tasks do).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State, Wrapper
from brax.envs.wrappers import training as brax_training

from rzjax.reward import potentials as pot
from rzjax.reward import shaping
from rzjax.reward.config import RewardZeroConfig
from rzjax.reward.embedder import Embedder, as_embedder, resolve_dtype

# Metrics the wrapper adds (present from reset on).
METRIC_KEYS = ("reward/zero", "reward/env", "potential", "activation")
# Bookkeeping kept in state.info; stripped before the inner step so inner envs never see it.
_INFO_KEYS = ("rz_step", "rz_phi_prev", "rz_phi0", "rz_s0_emb", "rz_new_episode")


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
    sentences = (goal,) if isinstance(goal, str) else tuple(goal)
    if not sentences or not all(isinstance(s, str) and s.strip() for s in sentences):
        raise ValueError(f"goal must be a non-empty sentence or list of sentences, got {goal!r}")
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


def _resolve_render_fn(env: Env, render_fn, camera, resolution: int, shadows: bool) -> Callable:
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
        from rzjax import render as rzr

        try:  # rzjax tasks take options=; a third-party render_fn(height, width) may not
            return maker(resolution, resolution, options=rzr.RenderOptions(shadows=False))
        except TypeError as e:
            raise ValueError(
                "RewardZeroConfig(shadows=False) needs env.render_fn(height, width, options=...) "
                f"or an explicit render_fn; {type(env).__name__}.render_fn rejected it: {e}"
            ) from e
    raise ValueError(
        "RewardZeroWrapper needs frames: pass render_fn(pipeline_state) -> uint8[H, W, 3], or "
        "wrap an env with a render_fn(height, width) method, or name a camera of env.mj_model"
    )


def strip_reward_zero(state: State) -> State:
    """The state without the wrapper's bookkeeping and metrics (e.g. to ``vmap`` an oracle)."""
    info = {k: v for k, v in state.info.items() if k not in _INFO_KEYS}
    metrics = {k: v for k, v in state.metrics.items() if k not in METRIC_KEYS}
    return state.replace(info=info, metrics=metrics)


class RewardZeroWrapper(Wrapper):
    """Adds the Reward-Zero reward to a batched Brax env (see module docstring)."""

    def __init__(
        self,
        env: Env,
        goal: str | Sequence[str] | None = None,
        clip: Any = None,
        camera: Any = None,
        render_fn: Callable | None = None,
        config: RewardZeroConfig = RewardZeroConfig(),
        *,
        caption_fn: Callable | None = None,
        text_embeddings: TextEmbeddings | None = None,
    ):
        super().__init__(env)
        if not isinstance(config, RewardZeroConfig):
            raise TypeError(f"config must be a RewardZeroConfig, got {type(config).__name__}")
        self._cfg = config
        self._caption_fn = caption_fn
        self._embedder = None
        self._render = None
        self._text = None
        if config.potential == "oracle":
            if not callable(getattr(env, "progress", None)):
                raise ValueError('potential="oracle" needs an env with a progress(state) method')
            return
        if clip is None:
            raise ValueError(f"potential={config.potential!r} needs a CLIP model (clip=...)")
        if config.potential == "caption" and caption_fn is None:
            raise ValueError('potential="caption" needs caption_fn(frames) -> int32[B, 77] tokens')
        self._embedder = as_embedder(clip, resolve_dtype(config.clip_dtype), config.clip_attention)
        resolution = config.resolution or int(self._embedder.image_size)
        self._render = _resolve_render_fn(env, render_fn, camera, resolution, config.shadows)
        self._text = text_embeddings or embed_text_once(
            self._embedder, goal_sentences(goal, env), config.baseline_prompts
        )

    @property
    def reward_config(self) -> RewardZeroConfig:
        """The Reward-Zero configuration."""
        return self._cfg

    @property
    def model_name(self) -> str:
        """The reward model's log label ("oracle progress" for the oracle potential)."""
        return "oracle progress" if self._embedder is None else self._embedder.name

    # -- in-graph pieces -----------------------------------------------------------------
    def _embed_states(self, pipeline_state: Any) -> jax.Array:
        """Render and embed every env of the batch (chunked when configured)."""

        def render_embed(data):
            frames = jax.vmap(self._render)(data)
            if self._cfg.potential == "caption":
                return self._embedder.embed_tokens(self._caption_fn(frames))
            return self._embedder.embed_images(frames)

        n = jax.tree_util.tree_leaves(pipeline_state)[0].shape[0]
        chunk = self._cfg.chunk_size
        if chunk is None or chunk >= n:
            return render_embed(pipeline_state)
        if n % chunk:
            raise ValueError(f"chunk_size={chunk} must divide the per-device batch of {n} envs")
        chunked = jax.tree_util.tree_map(
            lambda x: x.reshape((n // chunk, chunk) + x.shape[1:]), pipeline_state
        )
        emb = jax.lax.map(render_embed, chunked)
        return emb.reshape((n,) + emb.shape[2:])

    def _potential(self, state: State, s0_emb: jax.Array | None) -> tuple[jax.Array, jax.Array]:
        """(Phi[B], image embedding[B, D] or a dummy) of a batched state."""
        cfg = self._cfg
        if cfg.potential == "oracle":
            phi = jax.vmap(self.env.progress)(state).astype(jnp.float32)
            return phi, jnp.zeros(phi.shape + (1,), jnp.float32)
        emb = self._embed_states(state.pipeline_state)
        text = self._text
        if cfg.potential == "clip_direct":
            s0 = emb if s0_emb is None else s0_emb
            phi = pot.clip_direct_potential(emb, jnp.asarray(text.goal), s0, cfg.alpha)
        elif cfg.potential == "vlmrm":
            phi = pot.vlmrm_potential(
                emb, jnp.asarray(text.goal_embs), jnp.asarray(text.baseline_embs), cfg.vlmrm_alpha
            )
        else:  # caption
            phi = pot.caption_potential(emb, jnp.asarray(text.goal))
        return phi, emb

    @staticmethod
    def _split_info(state: State) -> tuple[State, dict]:
        own = {k: state.info[k] for k in _INFO_KEYS if k in state.info}
        return strip_reward_zero(state), own

    # -- Brax API -------------------------------------------------------------------------
    def reset(self, rng: jax.Array) -> State:
        """Reset the batch, embed s0 (render + CLIP) and initialise every reward metric."""
        state = self.env.reset(rng)
        if state.reward.ndim != 1:
            raise ValueError(
                "RewardZeroWrapper wraps a batched env (after brax VmapWrapper); got reward of "
                f"shape {state.reward.shape}"
            )
        phi0, emb0 = self._potential(state, None)
        cfg = self._cfg
        act0 = shaping.activation(phi0, cfg.tau, cfg.k)
        zeros = jnp.zeros_like(state.reward)
        info = dict(state.info)
        info.update(
            rz_step=jnp.zeros((), jnp.int32),
            rz_phi_prev=phi0,
            rz_phi0=phi0,
            rz_s0_emb=emb0,
            rz_new_episode=zeros,
        )
        metrics = dict(state.metrics)
        metrics.update({"reward/zero": zeros, "reward/env": state.reward, "potential": phi0,
                        "activation": act0})
        if "episode_metrics" in info:
            em = dict(info["episode_metrics"])
            em.update({k: jnp.zeros_like(state.reward) for k in METRIC_KEYS})
            info["episode_metrics"] = em
        return state.replace(info=info, metrics=metrics)

    def step(self, state: State, action: jax.Array) -> State:
        """Inner step, then (on invocation steps) render + embed + shape, added to the reward."""
        cfg = self._cfg
        inner, own = self._split_info(state)
        prev_episode_done = inner.info.get("episode_done")
        nstate = self.env.step(inner, action)

        count = own["rz_step"] + 1
        # With EpisodeWrapper below, AutoReset zeroes info["steps"] exactly where it swapped the
        # first state in (also right when nothing resets done envs, as in evaluation); without
        # it, fall back to our own "last step was done" flag.
        steps = inner.info.get("steps")
        new_ep = (steps == 0) if steps is not None else (own["rz_new_episode"] > 0)
        phi_prev = jnp.where(new_ep, own["rz_phi0"], own["rz_phi_prev"])
        s0_emb = own["rz_s0_emb"]
        if cfg.interval == 1:
            phi = self._potential(nstate, s0_emb)[0]
        else:
            phi = jax.lax.cond(
                shaping.is_invocation_step(count, cfg.interval),
                lambda: self._potential(nstate, s0_emb)[0],
                lambda: phi_prev,
            )
        ok = jnp.isfinite(phi)
        if "nan" in nstate.metrics:
            ok = ok & (nstate.metrics["nan"] == 0)
        phi = jnp.where(ok, phi, phi_prev)
        r_zero, act = shaping.completion_reward(
            phi, phi_prev, r_base=cfg.r_base, beta=cfg.beta, tau=cfg.tau, k=cfg.k
        )
        r_zero = jnp.where(ok, r_zero, 0.0)
        r_env = nstate.reward
        reward = shaping.combine_rewards(r_env, r_zero, mode=cfg.mode, weight=cfg.weight)

        info = dict(nstate.info)
        info.update(
            rz_step=count,
            rz_phi_prev=phi,
            rz_phi0=own["rz_phi0"],
            rz_s0_emb=s0_emb,
            rz_new_episode=nstate.done.astype(jnp.float32),
        )
        new_metrics = {"reward/zero": r_zero, "reward/env": r_env, "potential": phi,
                       "activation": act}
        metrics = dict(nstate.metrics)
        metrics.update(new_metrics)
        if "episode_metrics" in info and prev_episode_done is not None:
            # EpisodeWrapper (below us) already summed the env's metrics; add ours the same way.
            keep = 1.0 - prev_episode_done
            em = dict(info["episode_metrics"])
            for k, v in new_metrics.items():
                em[k] = em[k] * keep + v
            em["sum_reward"] = em["sum_reward"] + (reward - r_env)
            info["episode_metrics"] = em
        return nstate.replace(reward=reward, info=info, metrics=metrics)


def wrap_for_training(
    env: Env,
    episode_length: int = 1000,
    action_repeat: int = 1,
    randomization_fn: Callable | None = None,
    *,
    goal: str | Sequence[str] | None = None,
    clip: Any = None,
    camera: Any = None,
    render_fn: Callable | None = None,
    config: RewardZeroConfig = RewardZeroConfig(),
    caption_fn: Callable | None = None,
    text_embeddings: TextEmbeddings | None = None,
) -> Wrapper:
    """Vmap -> Episode -> RewardZero -> AutoReset; the ``wrap_env_fn`` for ``ppo.train``."""
    if randomization_fn is None:
        venv = brax_training.VmapWrapper(env)
    else:
        venv = brax_training.DomainRandomizationVmapWrapper(env, randomization_fn)
    venv = brax_training.EpisodeWrapper(venv, episode_length, action_repeat)
    venv = RewardZeroWrapper(
        venv, goal, clip, camera, render_fn, config,
        caption_fn=caption_fn, text_embeddings=text_embeddings,
    )
    return brax_training.AutoResetWrapper(venv)


def make_wrap_env_fn(
    env: Env,
    *,
    goal: str | Sequence[str] | None = None,
    clip: Any = None,
    camera: Any = None,
    render_fn: Callable | None = None,
    config: RewardZeroConfig = RewardZeroConfig(),
    caption_fn: Callable | None = None,
) -> Callable[..., Wrapper]:
    """A ``wrap_env_fn`` for ``ppo.train`` that encodes the goal text once for train and eval."""
    text = None
    if config.uses_clip:
        if clip is None:
            raise ValueError(f"potential={config.potential!r} needs a CLIP model (clip=...)")
        embedder = as_embedder(clip, resolve_dtype(config.clip_dtype), config.clip_attention)
        text = embed_text_once(embedder, goal_sentences(goal, env), config.baseline_prompts)
        clip = embedder
    return functools.partial(
        wrap_for_training, goal=goal, clip=clip, camera=camera, render_fn=render_fn,
        config=config, caption_fn=caption_fn, text_embeddings=text,
    )
