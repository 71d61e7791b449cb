"""Reusable checks for rzjax tasks, shared by the tests/test_task_*.py modules.

MJX compiles slowly on CPU, so a ``TaskHarness`` compiles exactly four functions per task
(vmapped reset, step, oracle act and progress) and every check reuses them; rollouts are
Python loops over the compiled step instead of separately compiled ``lax.scan``s. Build one
harness per test module with a module-scoped fixture.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rzjax.tasks as tasks
from rzjax.tasks.base import oracle as task_oracle

REQUIRED_METRICS = ("success", "fail", "nan")


class TaskHarness:
    """A task with its compiled batched functions (``n`` envs)."""

    def __init__(self, env, n: int = 4):
        self.env = env
        self.n = n
        self.reset = jax.jit(jax.vmap(env.reset))
        self.step = jax.jit(jax.vmap(env.step))
        self.progress = jax.jit(jax.vmap(env.progress))
        self._oracle = None
        self._act = None
        self._init = None

    def keys(self, seed: int = 0, n: int | None = None) -> jax.Array:
        """``n`` PRNG keys derived from ``seed``."""
        return jax.random.split(jax.random.PRNGKey(seed), n or self.n)

    def random_rollout(self, steps: int = 100, seed: int = 0) -> dict[str, np.ndarray]:
        """Uniform random actions in [-1, 1] for ``steps`` steps; stacked obs/reward/metrics."""
        state = self.reset(self.keys(seed))
        rng = jax.random.PRNGKey(seed + 1)
        out = {"obs": [], "reward": [], "done": [], "nan": []}
        for _ in range(steps):
            rng, k = jax.random.split(rng)
            act = jax.random.uniform(k, (self.n, self.env.action_size), minval=-1, maxval=1)
            state = self.step(state, act)
            out["obs"].append(np.asarray(state.obs))
            out["reward"].append(np.asarray(state.reward))
            out["done"].append(np.asarray(state.done))
            out["nan"].append(np.asarray(state.metrics["nan"]))
        return {k: np.stack(v, axis=1) for k, v in out.items()}

    def oracle_rollout(self, seeds) -> dict[str, np.ndarray]:
        """Run the oracle from the given integer seeds for one episode (no early stop).

        Returns arrays [len(seeds), T] of success, reward, dense (if present), progress, nan.
        """
        if self._oracle is None:
            self._oracle = task_oracle(self.env)
            self._act = jax.jit(jax.vmap(self._oracle.act))
            self._init = jax.jit(jax.vmap(self._oracle.init))
        keys = jnp.stack([jax.random.PRNGKey(int(s)) for s in seeds])
        if len(seeds) != self.n:
            raise ValueError(f"harness compiled for {self.n} envs, got {len(seeds)} seeds")
        state = self.reset(keys)
        ostate = self._init(state)
        out = {"success": [], "reward": [], "progress": [], "nan": [], "dense": []}
        out["progress0"] = np.asarray(self.progress(state))
        out["reward0"] = np.asarray(state.reward)
        for _ in range(self.env.episode_length):
            action, ostate = self._act(ostate, state)
            state = self.step(state, action)
            out["success"].append(np.asarray(state.metrics["success"]))
            out["reward"].append(np.asarray(state.reward))
            out["dense"].append(np.asarray(state.metrics.get("dense", state.reward)))
            out["progress"].append(np.asarray(self.progress(state)))
            out["nan"].append(np.asarray(state.metrics["nan"]))
        res = {k: np.stack(v, axis=1) for k, v in out.items() if isinstance(v, list)}
        res["progress0"], res["reward0"] = out["progress0"], out["reward0"]
        return res


# -- checks -------------------------------------------------------------------------------
def check_reset_and_step(h: TaskHarness, obs_size: int) -> None:
    """jit+vmap reset/step work, shapes are documented ones, required metrics exist."""
    env = h.env
    assert env.observation_size == obs_size
    state = h.reset(h.keys())
    assert state.obs.shape == (h.n, obs_size)
    assert state.obs.dtype == jnp.float32
    for k in REQUIRED_METRICS:
        assert k in state.metrics, f"metric {k!r} missing from reset"
    zero = jnp.zeros((h.n, env.action_size))
    nxt = h.step(state, zero)
    assert nxt.obs.shape == (h.n, obs_size)
    assert set(nxt.metrics) == set(state.metrics), "reset and step metrics differ"
    assert np.all(np.isfinite(np.asarray(nxt.reward)))
    assert env.dt == pytest.approx(0.05)
    assert isinstance(env.goal, str) and env.goal
    assert env.camera in [env.mj_model.camera(i).name for i in range(env.mj_model.ncam)]


def check_random_rollout(h: TaskHarness, steps: int = 100) -> dict:
    """No NaN in observations/rewards and no NaN-guard trips over random actions."""
    out = h.random_rollout(steps)
    assert np.all(np.isfinite(out["obs"])), "non-finite observation"
    assert np.all(np.isfinite(out["reward"])), "non-finite reward"
    assert out["nan"].max() == 0, "physics went NaN under random actions"
    return out


def check_nan_action(h: TaskHarness) -> None:
    """A NaN action is sanitised: finite reward and obs, flagged in ``metrics['bad_action']``."""
    state = h.reset(h.keys())
    act = jnp.zeros((h.n, h.env.action_size)).at[0, 0].set(jnp.nan)
    nxt = h.step(state, act)
    assert np.all(np.isfinite(np.asarray(nxt.reward)))
    assert np.all(np.isfinite(np.asarray(nxt.obs)))
    if "bad_action" in nxt.metrics:
        flags = np.asarray(nxt.metrics["bad_action"])
        assert flags[0] == 1 and np.all(flags[1:] == 0)


def check_bad_inputs(name: str, env) -> None:
    """Unknown task, unknown override and a wrong action shape raise clear ValueErrors."""
    with pytest.raises(ValueError, match="unknown env"):
        tasks.make(name + "_typo")
    with pytest.raises(ValueError, match="unknown override"):
        tasks.make(name, episode_lenght=3)
    spec = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match="action"):
        jax.eval_shape(env.step, spec, jnp.zeros(env.action_size + 1))


def check_config(name: str, expected: dict) -> None:
    """The default config is frozen and carries the documented ManiSkill constants."""
    cfg = tasks.default_config(name)
    assert dataclasses.is_dataclass(cfg)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.episode_length = 1  # type: ignore[misc]
    for k, v in expected.items():
        assert getattr(cfg, k) == pytest.approx(v), k


def check_oracle(h: TaskHarness, seeds, min_rate: float = 1.0) -> dict:
    """The oracle succeeds on ``seeds`` and progress/dense reward rise along its rollouts."""
    out = h.oracle_rollout(seeds)
    success_once = out["success"].max(axis=1)
    assert success_once.mean() >= min_rate, f"oracle success {success_once} on seeds {seeds}"
    assert out["nan"].max() == 0
    for i in range(len(seeds)):
        first = int(np.argmax(out["success"][i] > 0))
        prog = np.concatenate([[out["progress0"][i]], out["progress"][i, : first + 1]])
        rew = np.concatenate([[out["reward0"][i]], out["reward"][i, : first + 1]])
        assert rising(prog), f"progress does not rise on seed {seeds[i]}: {np.round(prog, 2)}"
        assert rising(rew), f"reward does not rise on seed {seeds[i]}: {np.round(rew, 2)}"
        assert np.all((prog >= 0) & (prog <= 1))
    return out


def rising(x: np.ndarray, frac: float = 0.6, tol: float = 1e-3) -> bool:
    """End above start and most steps non-decreasing (within ``tol``)."""
    x = np.asarray(x, dtype=np.float64)
    if len(x) < 2:
        return True
    steps = np.diff(x)
    return bool(x[-1] > x[0] + tol and np.mean(steps >= -tol) >= frac)


def mixed_rollout(task, keys, n_oracle: int, steps: int, nan_env: int, nan_step: int, *,
                  split_key: bool = False,
                  step_metrics=("success", "nan", "dense", "bad_action"),
                  step_extra=None, first_extra=None) -> tuple[dict, dict]:
    """One compiled jit(vmap) episode: envs [0, n_oracle) follow the oracle, the rest act
    randomly, and env ``nan_env`` gets a NaN action at step ``nan_step``.

    Each key is used as the reset key with ``fold_in(key, 1)`` for the actions (the keys of
    the 100-seed oracle measurement), or split into the two with ``split_key``. Returns numpy
    ``(first, traj)``: the reset state's obs/reward/progress/metrics (+ ``first_extra(s0)``)
    and per-step obs/reward/progress, ``step_metrics`` (+ ``step_extra(s)``), each [n, T].
    """
    orc = task_oracle(task)
    n = keys.shape[0]

    def episode(key, use_oracle, bad_env):
        if split_key:
            k_reset, k_act = jax.random.split(key)
        else:
            k_reset, k_act = key, jax.random.fold_in(key, 1)
        s0 = task.reset(k_reset)

        def body(carry, k):
            s, o, t = carry
            a_orc, o2 = orc.act(o, s)
            a_rand = jax.random.uniform(k, (task.action_size,), minval=-1.0, maxval=1.0)
            a = jnp.where(use_oracle, a_orc, a_rand)
            a = jnp.where(bad_env & (t == nan_step), jnp.nan, a)
            s = task.step(s, a)
            out = {"obs": s.obs, "reward": s.reward, "progress": task.progress(s),
                   **{m: s.metrics[m] for m in step_metrics},
                   **(step_extra(s) if step_extra else {})}
            return (s, o2, t + 1), out

        carry = (s0, orc.init(s0), jnp.int32(0))
        _, traj = jax.lax.scan(body, carry, jax.random.split(k_act, steps))
        first = {"obs": s0.obs, "reward": s0.reward, "progress": task.progress(s0),
                 "metrics": s0.metrics, **(first_extra(s0) if first_extra else {})}
        return first, traj

    use_oracle = jnp.arange(n) < n_oracle
    bad = jnp.arange(n) == nan_env
    first, traj = jax.jit(jax.vmap(episode))(keys, use_oracle, bad)
    return jax.tree.map(np.asarray, first), jax.tree.map(np.asarray, traj)
