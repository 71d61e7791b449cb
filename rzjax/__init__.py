"""Reward-Zero in JAX/MJX (see README.md). Importing it has no side effects."""
