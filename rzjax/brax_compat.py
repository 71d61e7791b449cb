"""Brax 0.14.2 on JAX >= 0.10: restore ``jax.device_put_replicated`` (removed in JAX 0.10).

Brax's PPO (``ppo/train.py``) and ``training/pmap.py`` still call it. ``install()`` defines it
with public JAX APIs, as the JAX pmap migration guide's drop-in replacement. It runs where Brax's
trainer is about to be used, never at import: in ``rzjax.train.train``, in
``RewardZero.wrap_env_fn`` (so also ``RewardZero.ppo_kwargs``), and wherever rzjax builds an env
(``rzjax.tasks.make``), so a user's own ``ppo.train`` on an rzjax env works with no call of
theirs.

Why not pin JAX instead: JAX 0.9.2 still has ``device_put_replicated``, but rzjax's fused CLIP
attention kernel needs JAX 0.10's Pallas (``jax.experimental.pallas.triton.dot``), flax >= 0.12.7
needs JAX >= 0.10, and the XLA:CPU settings of ``rzjax.xla_cpu`` were measured on jaxlib 0.10.
A Brax env built without rzjax, in an environment where rzjax is installed, needs
``rzjax.brax_compat.install()`` once before ``ppo.train`` (docs/training.md).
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
