"""Where rzjax is installed, a plain Brax script still works, and importing rzjax prints
nothing. Each check runs in a fresh interpreter: nothing earlier in the test session may have
patched JAX or imported mujoco.mjx."""

import importlib.metadata
import json
import math
import subprocess
import sys
import textwrap

# Brax 0.14.2's own PPO, called directly (no rzjax.train), on an env rzjax builds.
PLAIN_BRAX = textwrap.dedent("""
    import functools, json
    import jax
    from rzjax import xla_cpu
    xla_cpu.configure()
    had_it = hasattr(jax, "device_put_replicated")
    from brax.training.agents.ppo import networks, train as ppo
    from rzjax import tasks
    env = tasks.make("point_mass")
    make_policy, params, metrics = ppo.train(
        env, num_timesteps=160, episode_length=10, num_envs=4, batch_size=2,
        num_minibatches=2, unroll_length=5, num_updates_per_batch=1, num_evals=1,
        num_eval_envs=2, seed=0,
        run_evals=False,
        network_factory=functools.partial(networks.make_ppo_networks,
                                          policy_hidden_layer_sizes=(8,),
                                          value_hidden_layer_sizes=(8,)))
    finite = all(bool(jax.numpy.isfinite(x).all()) for x in jax.tree_util.tree_leaves(params))
    print(json.dumps({"had_it": had_it, "finite": finite,
                      "loss": float(metrics["training/total_loss"])}))
""")


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=600)


def test_brax_ppo_trains_an_rzjax_env_with_no_rzjax_trainer():
    out = _python(PLAIN_BRAX)
    assert out.returncode == 0, out.stderr[-3000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    jax_major_minor = tuple(int(x) for x in importlib.metadata.version("jax").split(".")[:2])
    assert got["had_it"] == (jax_major_minor < (0, 10))  # JAX 0.10 removed the function ...
    assert got["finite"] and math.isfinite(got["loss"])  # ... and Brax's PPO trained anyway


def test_importing_rzjax_prints_nothing():
    # the first importers of brax: the reward and task packages, evaluation
    modules = ["rzjax.reward", "rzjax.tasks", "rzjax.evaluate"]
    procs = {m: subprocess.Popen([sys.executable, "-c", f"import {m}"], stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True) for m in modules}
    for module, proc in procs.items():
        stdout, stderr = proc.communicate(timeout=300)
        assert proc.returncode == 0, (module, stderr[-2000:])
        assert stdout == "", (module, stdout)
    # building networks and loading Brax's checkpoint code (imports inside functions) too
    out = _python("from rzjax.ppo_config import PPOConfig\nPPOConfig().network_factory()\n"
                  "from rzjax import run_folder\nrun_folder.newest_good_checkpoint('/nowhere')")
    assert out.returncode == 0 and out.stdout == "", out.stdout + out.stderr[-2000:]
