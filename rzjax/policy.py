"""A trained run back as a policy: ``load_policy(run_dir) -> LoadedPolicy(policy, env, ...)``.

The run's ``metadata.json`` rebuilds its config (``rzjax.run_config``), hence its unshaped env
and its networks (sizes, activation, policy head); the checkpoint holds the parameters
(observation normaliser, policy, value). ``policy(obs, key) -> (action, extras)`` is Brax's
inference function: pure, so it jits and vmaps.

Every checkpoint also carries ``ppo_network_config.json``, the file Brax's own
``brax.training.agents.ppo.checkpoint.load_policy(path)`` reads. Brax 0.14.2 writes ``None``
for the kernel initialisers it does not set but cannot read ``None`` back (``load_config``
looks every initialiser name up), so that copy leaves them out: they default to ``None``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, NamedTuple

from rzjax import quiet_imports
from rzjax.errors import UserError
from rzjax.run_folder import BRAX_PPO_CONFIG

__all__ = ["BRAX_PPO_CONFIG", "LoadedPolicy", "find_checkpoint", "load_policy",
           "make_policy_factory", "save_checkpoint"]



class LoadedPolicy(NamedTuple):
    """What ``load_policy`` returns."""

    policy: Callable  # policy(obs, key) -> (action, extras); jit-able
    env: Any  # the run's unshaped env (what evaluation runs)
    config: Any  # the run's ExperimentConfig
    checkpoint: str  # the checkpoint folder the parameters come from
    step: int  # its env step
    params: Any  # (normalizer, policy, value) parameters
    make_policy: Callable  # make_policy(params, deterministic=True) -> policy


def make_policy_factory(network_factory: Callable, observation_size: Any, action_size: int,
                        normalize_observations: bool) -> Callable:
    """Brax's ``make_policy(params, deterministic=...)`` for networks from ``network_factory``."""
    with quiet_imports.quiet():  # mujoco.mjx's import notices (via brax)
        from brax.training.acme import running_statistics
        from brax.training.agents.ppo import networks as ppo_networks

    normalize = running_statistics.normalize if normalize_observations else (lambda x, _: x)
    network = network_factory(observation_size, action_size,
                              preprocess_observations_fn=normalize)
    return ppo_networks.make_inference_fn(network)


def save_checkpoint(ckpt_dir: str, step: int, params: Any, config: Any) -> str:
    """Brax's checkpoint of ``params`` at ``ckpt_dir/<step:012d>`` (whole or not at all), plus
    the file Brax's PPO ``load_policy`` reads; returns the folder."""
    from rzjax.run_folder import save_checkpoint as save

    return save(ckpt_dir, step, params, config)


def find_checkpoint(run_dir: str, step: int | None = None) -> tuple[str, int]:
    """(folder, step) of checkpoint ``step`` of a run, or of its newest loadable one."""
    from rzjax.run_folder import checkpoint_complete, newest_good_checkpoint

    ckpt_dir = os.path.join(run_dir, "checkpoints")
    if step is None:
        path, found = newest_good_checkpoint(ckpt_dir, log=lambda m: None)
        if path is None:
            raise UserError(f"{run_dir} has no complete checkpoint (looked in {ckpt_dir})")
        return path, found
    path = os.path.join(ckpt_dir, f"{step:012d}")
    if not checkpoint_complete(path):
        have = sorted(int(d) for d in os.listdir(ckpt_dir) if d.isdigit()) \
            if os.path.isdir(ckpt_dir) else []
        raise UserError(f"{run_dir} has no complete checkpoint at step {step}; steps: "
                        f"{', '.join(map(str, have)) or 'none'}")
    return path, step


def load_policy(run_dir: str | os.PathLike, step: int | None = None, *,
                deterministic: bool = True, env: Any = None) -> LoadedPolicy:
    """The policy of a run folder's newest (or ``step``'s) checkpoint, with the run's env.

    ``env`` replaces the env the run's config names (your own env, or one built once).
    """
    with quiet_imports.quiet():
        from brax.training import checkpoint as brax_ckpt

    from rzjax import tasks
    from rzjax.run_config import experiment_from_metadata, read_metadata

    run_dir = os.path.abspath(os.fspath(run_dir))
    config = experiment_from_metadata(read_metadata(run_dir))
    path, found = find_checkpoint(run_dir, step)
    env = env if env is not None else tasks.make(config.task, **dict(config.task_overrides))
    make_policy = make_policy_factory(config.ppo.network_factory(), env.observation_size,
                                      env.action_size, config.ppo.normalize_observations)
    params = brax_ckpt.load(path)
    return LoadedPolicy(make_policy(params, deterministic=deterministic), env, config, path,
                        found, params, make_policy)
