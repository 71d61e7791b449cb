"""Brax 0.14.2 on JAX >= 0.10: restore ``jax.device_put_replicated`` (removed in JAX 0.10).

Brax's PPO (``ppo/train.py``) and ``training/pmap.py`` still call it. ``install()`` defines it
with public JAX APIs, as the JAX pmap migration guide's drop-in replacement. It runs where Brax's
trainer is about to be used, never at import: in ``rzjax.train.train`` and in
``RewardZero.wrap_env_fn`` (so also ``RewardZero.ppo_kwargs``), the two ways rzjax hands an env
to ``ppo.train``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec


def device_put_replicated(x, devices):
    """Stack ``x`` once per device along a new leading axis, sharded over ``devices``."""
    devices = list(devices)
    # Name the mesh axis like Brax's pmap axis ("i"): pmap outputs then carry the same sharding
    # as this input, and Brax's second training epoch does not recompile.
    sharding = NamedSharding(Mesh(np.asarray(devices), ("i",)), PartitionSpec("i"))

    def put(a):
        a = jnp.asarray(a)
        return jax.device_put(jnp.broadcast_to(a, (len(devices),) + a.shape), sharding)

    return jax.tree_util.tree_map(put, x)


def install() -> None:
    """Define ``jax.device_put_replicated`` if this JAX no longer has it (idempotent)."""
    try:
        jax.device_put_replicated  # noqa: B018  (probe: raises AttributeError when removed)
    except AttributeError:
        jax.device_put_replicated = device_put_replicated
