"""Steady-state PPO training throughput (env-steps/s) through ``rzjax.train.train``.

Shared by ``train_throughput.py`` and ``scaling.py`` (``from ppo_sps import ...``: bench/ is on
sys.path when they run).
"""

from __future__ import annotations

import dataclasses
import time

from rzjax.experiment import Callback, ExperimentConfig


def random_weight_clip(name: str = "ViT-B-32", seed: int = 0):
    """A ``LoadedCLIP`` with the named architecture and RANDOM weights (same FLOPs as real)."""
    import jax

    from rzjax import clip as rzclip

    config = rzclip.get_config(name, random_fixture=True)
    params = rzclip.init_params(config, jax.random.PRNGKey(seed))
    return rzclip.LoadedCLIP(params, config, rzclip.tiny_random(seed).tokenizer)


def measure_ppo_sps(config: ExperimentConfig, *, clip_model=None, env=None,
                    updates_per_epoch: int = 10, epochs: int = 2) -> dict:
    """Train ``epochs`` epochs of ``updates_per_epoch`` PPO updates; sps of the last epoch.

    The first epoch includes compilation; the last one is steady state (Brax's own
    ``training/sps``, which times only the compiled epoch). No evaluations, no host callbacks.
    """
    from rzjax.train import train

    ppo = config.ppo
    steps = epochs * updates_per_epoch * ppo.env_steps_per_update
    config = dataclasses.replace(
        config, ppo=dataclasses.replace(ppo, num_timesteps=steps, num_evals=epochs + 1),
        evaluate=False, train_metrics=False)
    sps: list[float] = []
    t_epochs: list[float] = []
    t0 = time.time()

    class Timer(Callback):
        def on_eval(self, row):
            if row["step"] > 0:
                sps.append(row["training/sps"])
                t_epochs.append(time.time() - t0)

    train(config, [Timer()], env=env, clip_model=clip_model)
    import jax

    devices = min(config.max_devices or jax.local_device_count(), jax.local_device_count())
    return {"env_steps_per_s": sps[-1], "first_epoch_sps": sps[0], "wall_s": time.time() - t0,
            "steps": steps, "devices": devices, "num_envs": ppo.num_envs,
            "first_epoch_s": t_epochs[0]}
