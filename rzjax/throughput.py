"""Steady-state PPO training throughput (env-steps/s) for benchmarks; host-side helper."""

from __future__ import annotations

import functools
import time
from typing import Any

from rzjax.ppo_config import PPOConfig


def random_weight_clip(name: str = "ViT-B-32", seed: int = 0):
    """A ``LoadedCLIP`` with the named architecture and RANDOM weights (same FLOPs as real)."""
    import jax

    from rzjax import clip as rzclip

    config = rzclip.get_config(name, random_fixture=True)
    params = rzclip.init_params(config, jax.random.PRNGKey(seed))
    return rzclip.LoadedCLIP(params, config, rzclip.tiny_random(seed).tokenizer)


def measure_ppo_sps(
    env: Any,
    wrap_env_fn: Any,
    ppo: PPOConfig,
    *,
    updates_per_epoch: int = 10,
    epochs: int = 2,
    seed: int = 0,
    max_devices: int | None = None,
) -> dict:
    """Train ``epochs`` epochs of ``updates_per_epoch`` PPO updates; sps of the last epoch.

    The first epoch includes compilation; the last one is steady state (Brax's own
    ``training/sps``, which times only the compiled epoch). No evals, no host callbacks.
    """
    import jax
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo_train

    from rzjax import brax_compat

    brax_compat.install()
    devices = min(max_devices or jax.local_device_count(), jax.local_device_count())
    ppo.validate(devices)
    steps = epochs * updates_per_epoch * ppo.env_steps_per_update
    sps: list[float] = []
    t_epochs: list[float] = []
    t0 = time.time()

    def progress(step, metrics):
        sps.append(float(metrics["training/sps"]))
        t_epochs.append(time.time() - t0)

    nf = functools.partial(ppo_networks.make_ppo_networks,
                           policy_hidden_layer_sizes=ppo.policy_hidden,
                           value_hidden_layer_sizes=ppo.value_hidden)
    kwargs = {**ppo.brax_kwargs(), "num_timesteps": steps, "num_evals": epochs + 1}
    ppo_train.train(env, **kwargs, episode_length=int(getattr(env, "episode_length", 50)),
                    wrap_env_fn=wrap_env_fn, network_factory=nf, seed=seed, run_evals=False,
                    num_eval_envs=ppo.num_eval_envs, progress_fn=progress,
                    max_devices_per_host=devices)
    wall = time.time() - t0
    return {"env_steps_per_s": sps[-1], "first_epoch_sps": sps[0], "wall_s": wall,
            "steps": steps, "devices": devices, "num_envs": ppo.num_envs,
            "first_epoch_s": t_epochs[0]}
