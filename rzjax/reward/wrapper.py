"""The in-graph half of Reward-Zero: the Brax wrapper over a batched env, and the training stack.

``RewardZeroEnv`` sits on a *batched* env (after Brax's VmapWrapper) so that the decision to
render and run CLIP is one ``lax.cond`` on a global step counter for the whole batch: a per-env
cond under ``vmap`` would lower to a select and compute both branches. The training stack is
Vmap -> Episode -> RewardZero -> AutoReset (``training_stack``, a free function like Brax's
``wrap``; the auto-reset is ``AnyStateAutoReset``). Everything it needs from the
host (embedder, goal embeddings, render function, config) comes in one ``RewardZero`` value
(``rzjax.reward.reward_zero``), built once.

States: a Brax ``State`` renders from ``state.pipeline_state``; a MuJoCo Playground-style state
(a struct with ``data``, ``obs``, ``reward``, ``done``, ``metrics``, ``info`` and no
``pipeline_state``) renders from ``state.data``. The state type is kept as it is.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State, Wrapper
from brax.envs.wrappers import training as brax_training

from rzjax.reward import potentials as pot
from rzjax.reward import shaping
from rzjax.reward.config import RewardZeroConfig

if TYPE_CHECKING:
    from rzjax.reward.reward_zero import RewardZero

# Metrics the wrapper adds (present from reset on).
METRIC_KEYS = ("reward/zero", "reward/env", "potential", "activation")
# Per-episode statistics the wrapper keeps in info["episode_metrics"] (beside the per-episode
# sums of METRIC_KEYS): Phi's mean, lowest and highest value over the episode's steps and the
# bonus activation's mean. Brax's training-episode logger averages them over finished episodes.
EPISODE_STAT_KEYS = ("potential/mean", "potential/min", "potential/max", "activation/mean")
# Bookkeeping kept in state.info; stripped before the inner step so inner envs never see it.
_INFO_KEYS = ("rz_step", "rz_phi_prev", "rz_phi0", "rz_s0_emb", "rz_new_episode", "rz_ep_len")


def physics_field(state: Any) -> str:
    """Where a state keeps its simulator data: "pipeline_state" (Brax) or "data" (Playground)."""
    if hasattr(state, "pipeline_state"):
        return "pipeline_state"
    if hasattr(state, "data"):
        return "data"
    raise ValueError(
        f"{type(state).__name__} has neither a pipeline_state (Brax State) nor a data field "
        "(MuJoCo Playground State): Reward-Zero has nothing to render"
    )


def strip_reward_zero(state: Any) -> Any:
    """The state without the wrapper's bookkeeping and metrics (e.g. to ``vmap`` an oracle)."""
    info = {k: v for k, v in state.info.items() if k not in _INFO_KEYS}
    metrics = {k: v for k, v in state.metrics.items() if k not in METRIC_KEYS}
    return state.replace(info=info, metrics=metrics)


class RewardZeroEnv(Wrapper):
    """Adds the Reward-Zero reward of ``reward_zero`` to a batched env (see module docstring)."""

    def __init__(self, env: Env, reward_zero: RewardZero):
        super().__init__(env)
        self.reward_zero = reward_zero

    @property
    def reward_config(self) -> RewardZeroConfig:
        """The Reward-Zero configuration."""
        return self.reward_zero.config

    @property
    def model_name(self) -> str:
        """The reward model's log label (``rzjax.reward.describe``)."""
        return self.reward_zero.model_name

    # -- in-graph pieces -----------------------------------------------------------------
    def _potential(self, state: Any, s0_emb: jax.Array | None) -> tuple[jax.Array, jax.Array]:
        """(Phi[B], image embedding[B, D] or a dummy) of a batched state."""
        rz = self.reward_zero
        if rz.config.potential == "oracle":
            phi = oracle_potential(rz.config, jax.vmap(rz.progress_fn)(state))
            return phi, jnp.zeros(phi.shape + (1,), jnp.float32)
        emb = embed_physics(rz, getattr(state, physics_field(state)))
        return potential_of_embeddings(rz, emb, emb if s0_emb is None else s0_emb), emb

    def _threshold(self, phi0: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(tau_e, k_e) per env from its episode's start potential (``shaping.threshold``)."""
        cfg = self.reward_zero.config
        return shaping.threshold(phi0, tau_mode=cfg.tau_mode, tau=cfg.tau, k=cfg.k,
                                 span=cfg.tau_span)

    # -- Brax API -------------------------------------------------------------------------
    def reset(self, rng: jax.Array) -> State:
        """Reset the batch, embed s0 (render + CLIP) and initialise every reward metric."""
        state = self.env.reset(rng)
        if state.reward.ndim != 1:
            raise ValueError(
                "RewardZero wraps a batched env (after brax VmapWrapper); got reward of "
                f"shape {state.reward.shape}"
            )
        phi0, emb0 = self._potential(state, None)
        act0 = shaping.activation(phi0, *self._threshold(phi0))
        zeros = jnp.zeros_like(state.reward)
        info = dict(state.info)
        info.update(
            rz_step=jnp.zeros((), jnp.int32),
            rz_phi_prev=phi0,
            rz_phi0=phi0,
            rz_s0_emb=emb0,
            rz_new_episode=zeros,
            rz_ep_len=zeros,
        )
        metrics = dict(state.metrics)
        metrics.update({"reward/zero": zeros, "reward/env": state.reward, "potential": phi0,
                        "activation": act0})
        if "episode_metrics" in info:
            em = dict(info["episode_metrics"])
            em.update({k: zeros for k in METRIC_KEYS + EPISODE_STAT_KEYS})
            info["episode_metrics"] = em
        return state.replace(info=info, metrics=metrics)

    def step(self, state: State, action: jax.Array) -> State:
        """Inner step, then (on invocation steps) render + embed + shape, added to the reward."""
        cfg = self.reward_zero.config
        own = {k: state.info[k] for k in _INFO_KEYS if k in state.info}
        inner = strip_reward_zero(state)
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
        tau_e, k_e = self._threshold(own["rz_phi0"])
        r_zero, act = shaping.completion_reward(
            phi, phi_prev, r_base=cfg.r_base, beta=cfg.beta, tau=tau_e, k=k_e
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
            rz_ep_len=own["rz_ep_len"],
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
            n = own["rz_ep_len"] * keep + 1.0  # this step's index in its episode, from 1
            em.update(episode_stats(em, phi, act, n))
            info["rz_ep_len"] = n
            info["episode_metrics"] = em
        return nstate.replace(reward=reward, info=info, metrics=metrics)


def oracle_potential(config: RewardZeroConfig, progress: jax.Array) -> jax.Array:
    """The oracle potential: oracle_start + (oracle_goal - oracle_start) * progress."""
    progress = jnp.asarray(progress, jnp.float32)
    return config.oracle_start + config.oracle_span * progress


def embed_physics(rz: RewardZero, physics: Any) -> jax.Array:
    """Render and embed a batch of physics states (chunked when configured): float32[B, D]."""

    def render_embed(data):
        frames = jax.vmap(rz.render_fn)(data)
        if rz.config.potential == "caption":
            return rz.embedder.embed_tokens(rz.caption_fn(frames))
        return rz.embedder.embed_images(frames)

    n = jax.tree_util.tree_leaves(physics)[0].shape[0]
    chunk = rz.config.chunk_size
    if chunk is None or chunk >= n:
        return render_embed(physics)
    if n % chunk:
        raise ValueError(f"chunk_size={chunk} must divide the per-device batch of {n} envs")
    chunked = jax.tree_util.tree_map(
        lambda x: x.reshape((n // chunk, chunk) + x.shape[1:]), physics
    )
    emb = jax.lax.map(render_embed, chunked)
    return emb.reshape((n,) + emb.shape[2:])


def potential_of_embeddings(rz: RewardZero, emb: jax.Array, s0_emb: jax.Array) -> jax.Array:
    """Phi[B] of a CLIP potential from the states' embeddings and their episodes' s0 ones."""
    cfg, text = rz.config, rz.text
    if cfg.potential == "clip_direct":
        return pot.clip_direct_potential(emb, jnp.asarray(text.goal), s0_emb, cfg.alpha)
    if cfg.potential == "vlmrm":
        return pot.vlmrm_potential(
            emb, jnp.asarray(text.goal_embs), jnp.asarray(text.baseline_embs), cfg.vlmrm_alpha
        )
    return pot.caption_potential(emb, jnp.asarray(text.goal))


def episode_stats(em: dict, phi: jax.Array, act: jax.Array, n: jax.Array) -> dict:
    """Running ``EPISODE_STAT_KEYS`` of an episode after its ``n``-th step (n = 1 restarts)."""
    first = n <= 1.0
    return {
        "potential/mean": em["potential/mean"] + (phi - em["potential/mean"]) / n,
        "potential/min": jnp.where(first, phi, jnp.minimum(em["potential/min"], phi)),
        "potential/max": jnp.where(first, phi, jnp.maximum(em["potential/max"], phi)),
        "activation/mean": em["activation/mean"] + (act - em["activation/mean"]) / n,
    }


class AnyStateAutoReset(brax_training.AutoResetWrapper):
    """Brax's ``AutoResetWrapper``, which also resets Playground-style states (``state.data``).

    Brax states go through Brax's own code unchanged; for a state with ``data`` the same
    cached-first-state reset is applied to ``data`` and ``obs`` (info is not reset, and
    ``info["steps"]`` is zeroed where an episode restarts, as Brax does).
    """

    def reset(self, rng: jax.Array) -> Any:
        """Reset and cache the first simulator data and observation for later auto-resets."""
        state = self.env.reset(rng)
        field = physics_field(state)
        state.info[f"first_{field}"] = getattr(state, field)
        state.info["first_obs"] = state.obs
        return state

    def step(self, state: Any, action: jax.Array) -> Any:
        """Step; where the episode ended, swap the cached first data and observation in."""
        if physics_field(state) == "pipeline_state":
            return super().step(state, action)
        if "steps" in state.info:
            steps = state.info["steps"]
            state.info.update(steps=jnp.where(state.done, jnp.zeros_like(steps), steps))
        state = self.env.step(state.replace(done=jnp.zeros_like(state.done)), action)
        done = state.done

        def where_done(first, x):
            if done.shape and done.shape[0] != x.shape[0]:  # not batched like the envs
                return x
            d = jnp.reshape(done, done.shape[:1] + (1,) * (x.ndim - 1)) if done.shape else done
            return jnp.where(d, first, x)

        data = jax.tree.map(where_done, state.info["first_data"], state.data)
        obs = jax.tree.map(where_done, state.info["first_obs"], state.obs)
        return state.replace(data=data, obs=obs)


def training_stack(
    env: Env,
    episode_length: int = 1000,
    action_repeat: int = 1,
    randomization_fn: Callable | None = None,
    reward_zero: RewardZero | None = None,
) -> Wrapper:
    """Vmap -> Episode -> [RewardZero] -> AutoReset; without ``reward_zero`` Brax's plain stack."""
    if randomization_fn is None:
        venv = brax_training.VmapWrapper(env)
    else:
        venv = brax_training.DomainRandomizationVmapWrapper(env, randomization_fn)
    venv = brax_training.EpisodeWrapper(venv, episode_length, action_repeat)
    if reward_zero is not None:
        venv = RewardZeroEnv(venv, reward_zero)
    return AnyStateAutoReset(venv)
