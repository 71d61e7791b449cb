"""Reward-Zero in JAX/MJX (see README.md)."""

from rzjax import quiet_imports as _quiet_imports

_quiet_imports.install()  # mujoco.mjx's "Failed to import warp" prints; see quiet_imports.py
