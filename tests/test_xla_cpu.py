"""rzjax.xla_cpu: the fast XLA:CPU flags, where they are set, and that MJX's results stay."""

import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rzjax.tasks as tasks
from rzjax import train_cli, xla_cpu

FLAG = "--xla_cpu_use_fusion_emitters=false"


def test_with_flags_appends_and_keeps_what_the_user_set():
    assert xla_cpu.with_flags("") == FLAG
    devices = "--xla_force_host_platform_device_count=4"
    assert xla_cpu.with_flags(f" {devices} ") == f"{devices} {FLAG}"
    assert xla_cpu.with_flags(xla_cpu.with_flags(devices)) == f"{devices} {FLAG}"
    mine = "--xla_cpu_use_fusion_emitters=true"
    assert xla_cpu.with_flags(mine) == mine


def test_configure_a_child_environment():
    env = {"XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    assert xla_cpu.configure(env)
    assert env == {
        "XLA_FLAGS": f"--xla_force_host_platform_device_count=2 {FLAG}",
        "PJRT_NPROC": "1",
    }


@pytest.mark.parametrize("name", ["PJRT_NPROC", "NPROC"])
def test_configure_keeps_a_pool_size_the_user_set(name):
    env = {"XLA_FLAGS": FLAG, name: "8"}
    assert xla_cpu.configure(env)
    assert env == {"XLA_FLAGS": FLAG, name: "8"}


def test_configure_refuses_an_untested_jaxlib(monkeypatch):
    # XLA aborts on a flag it does not know: a jaxlib without the flag must never see it
    monkeypatch.setattr(xla_cpu, "_jaxlib_version", lambda: "0.99.0")
    env = {}
    with pytest.warns(UserWarning, match="0.99.0"):
        assert not xla_cpu.configure(env)
    assert env == {}


def test_configure_after_jax_started_warns_and_changes_nothing(monkeypatch):
    jax.devices()
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    with pytest.warns(UserWarning, match="after JAX started"):
        assert not xla_cpu.configure()
    assert "XLA_FLAGS" not in os.environ


FRESH_PROCESS = """
import os
from rzjax import xla_cpu
assert xla_cpu.configure() and xla_cpu.configure()
print(os.environ["XLA_FLAGS"], os.environ["PJRT_NPROC"])
import glob
import jax, jax.numpy as jnp

def f(x):
    return jnp.sin(x) * jnp.cos(x[::-1]) + jnp.tanh(x).sum()

def hlo(**options):
    return jax.jit(f, compiler_options=options).lower(jnp.ones(64)).compile().as_text()

print(len(jax.devices()), hlo() == hlo(**xla_cpu.COMPILER_OPTIONS),
      hlo() == hlo(xla_cpu_use_fusion_emitters=True))
names = [open(f).read().strip() for f in glob.glob("/proc/self/task/*/comm")]
print(names.count("tf_XLAEigen") if names else "no /proc")
"""


def test_configure_in_a_fresh_process_reaches_xla():
    # the user's flag stays, ours is added once, and XLA compiles with it (it is the
    # same program as one compiled with COMPILER_OPTIONS, not the default one), and
    # XLA:CPU's intra-op pool gets one worker thread (Linux names them tf_XLAEigen)
    dropped = ("JAX_COMPILATION_CACHE_DIR", "PJRT_NPROC", "NPROC")
    env = {k: v for k, v in os.environ.items() if k not in dropped}
    env["XLA_FLAGS"] = "--xla_force_host_platform_device_count=1"  # N devices: N threads
    env["JAX_PLATFORMS"] = "cpu"
    out = subprocess.run(
        [sys.executable, "-c", FRESH_PROCESS],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout.splitlines()
    assert out[:2] == [f"--xla_force_host_platform_device_count=1 {FLAG} 1", "1 True False"]
    assert out[2] in ("1", "no /proc")


def test_train_cli_sets_the_flags_before_jax_starts(monkeypatch):
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    monkeypatch.setattr(xla_cpu, "_jax_started", lambda: False)  # as in a fresh process
    with pytest.raises(SystemExit):  # a bad flag: exits before anything compiles
        train_cli.main(["--task", "point_mass", "--interval", "0"])
    assert os.environ["XLA_FLAGS"] == FLAG


def test_every_command_line_sets_the_flags(monkeypatch):
    # rzjax.cli.run_main (all CLIs: training, completion-sense, episodes, convert) sets them
    from rzjax.cli import run_main

    for name in ("XLA_FLAGS", "PJRT_NPROC", "NPROC"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(xla_cpu, "_jax_started", lambda: False)  # as in a fresh process
    seen = {}
    assert run_main(lambda argv: seen.update(os.environ) or 0, []) == 0
    assert seen["XLA_FLAGS"] == FLAG and seen["PJRT_NPROC"] == "1"


@pytest.mark.skipif(jax.default_backend() != "cpu", reason="XLA:CPU compiler setting")
def test_fast_cpu_compile_keeps_push_cube_results():
    env = tasks.make("push_cube")
    n, steps = 2, 3
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), n))
    actions = jax.random.uniform(
        jax.random.PRNGKey(1), (steps, n, env.action_size), minval=-1.0, maxval=1.0
    )

    def rollout(s, acts):
        return jax.lax.scan(lambda c, a: (jax.vmap(env.step)(c, a), None), s, acts)[0]

    ref = jax.jit(rollout, compiler_options={"xla_cpu_use_fusion_emitters": True})(state, actions)
    fast = jax.jit(rollout, compiler_options=xla_cpu.COMPILER_OPTIONS)(state, actions)
    moved = jnp.max(jnp.abs(ref.pipeline_state.qpos - state.pipeline_state.qpos))
    assert moved > 0.05  # the arm really moved, so the comparison means something
    for a, b in [
        (fast.pipeline_state.qpos, ref.pipeline_state.qpos),
        (fast.pipeline_state.qvel, ref.pipeline_state.qvel),
        (fast.obs, ref.obs),
        (fast.reward, ref.reward),
    ]:
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=2e-4, rtol=1e-4)
