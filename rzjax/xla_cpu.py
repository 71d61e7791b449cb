"""XLA:CPU compiler settings that make MJX physics a few hundred times faster on a CPU.

With XLA's CPU fusion emitters (jaxlib's default), a handful of the fusions XLA builds for
MJX's kinematics (the quaternion chain down the Panda's body tree) are slow to run. XLA's older
elemental emitters (``--xla_cpu_use_fusion_emitters=false``) run the same step a few hundred
times faster, compile it no slower, and agree with the default to float32 rounding
(measured: bench/cpu_physics.py, docs/benchmarks.md, "Physics (CPU)"). Only XLA:CPU reads
``xla_cpu_*`` flags: GPU programs are unchanged.

XLA reads ``XLA_FLAGS`` once, when JAX starts its backends, so ``configure()`` must run before
JAX's first computation (every rzjax command line calls it first thing); later it warns and
changes nothing. ``jax.jit(fn, compiler_options=COMPILER_OPTIONS)`` applies the setting to one
function at any time. Nothing here runs at import.

``ENV`` gives XLA:CPU's intra-op thread pool one thread (``PJRT_NPROC=1``). jaxlib 0.10's batched
LAPACK kernels split a batch across that pool and block until it is done; MJX factors a 15x15
matrix per env several times a step (Cholesky: mass matrix, Newton solver, implicitfast
integrator), and from 178 envs on (batch x 15^3 / 3 >= 200,000) two such kernels running at once
on the two workers of a 2-core machine wait for each other forever. With one thread jaxlib runs
every batch inline: the same LAPACK calls, so the same results. A ``PJRT_NPROC`` or ``NPROC``
that the user set is kept.
"""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import MutableMapping

__all__ = ["COMPILER_OPTIONS", "ENV", "FLAGS", "configure", "with_flags"]

FLAGS = {"xla_cpu_use_fusion_emitters": "false"}
COMPILER_OPTIONS = {k: v == "true" for k, v in FLAGS.items()}  # the same, for jax.jit
ENV = {"PJRT_NPROC": "1"}
# XLA:CPU sizes its intra-op pool from the first of these that is set (else the core count).
_POOL_SIZE_VARS = ("PJRT_NPROC", "NPROC")
# XLA aborts the process on a flag it does not know, so the flags go only to jaxlib
# releases they were checked with.
TESTED_JAXLIB = ("0.10.",)


def with_flags(xla_flags: str) -> str:
    """``xla_flags`` plus every flag of ``FLAGS`` it does not name (a flag already set wins)."""
    named = {f.lstrip("-").split("=", 1)[0] for f in xla_flags.split()}
    extra = [f"--{k}={v}" for k, v in FLAGS.items() if k not in named]
    return " ".join([xla_flags.strip(), *extra]).strip()


def _jaxlib_version() -> str:
    from importlib.metadata import version

    return version("jaxlib")


def _jax_started() -> bool:
    if "jax" not in sys.modules:
        return False
    from jax._src import xla_bridge

    return xla_bridge.backends_are_initialized()


def _missing_env(env: MutableMapping[str, str]) -> dict[str, str]:
    if any(env.get(name) for name in _POOL_SIZE_VARS):
        return {}  # the user sized the pool
    return dict(ENV)


def configure(environ: MutableMapping[str, str] | None = None) -> bool:
    """Add ``FLAGS`` to ``XLA_FLAGS`` and ``ENV`` (this process's, or ``environ`` for a child).

    True when ``XLA_FLAGS`` names every flag and the intra-op pool size is set (values the user
    set are kept). False, with a warning, when this process's JAX has already started (XLA read
    its settings then) or when the installed jaxlib is not one the settings were checked with.
    """
    env = os.environ if environ is None else environ
    current = env.get("XLA_FLAGS", "")
    if with_flags(current) == current.strip() and not _missing_env(env):
        return True  # already set (by an earlier call or by the user)
    version = _jaxlib_version()
    if not version.startswith(TESTED_JAXLIB):
        warnings.warn(
            f"rzjax.xla_cpu: flags {FLAGS} were checked with jaxlib "
            f"{'/'.join(v + 'x' for v in TESTED_JAXLIB)}, not {version}; not set "
            "(MJX on CPU may be ~250x slower)",
            stacklevel=2,
        )
        return False
    if environ is None and _jax_started():
        warnings.warn(
            "rzjax.xla_cpu.configure() ran after JAX started, so XLA keeps its "
            "settings: call it before any JAX computation, or start python with "
            f"XLA_FLAGS='{with_flags(current)}'"
            + "".join(f" {k}={v}" for k, v in _missing_env(env).items()),
            stacklevel=2,
        )
        return False
    env["XLA_FLAGS"] = with_flags(current)
    env.update(_missing_env(env))
    return True
