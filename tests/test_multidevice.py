"""PPO with the Reward-Zero wrapper on 4 fake CPU devices (pmap over envs), in a subprocess."""

import json
import os
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import functools, json, jax, jax.numpy as jnp, numpy as np
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo_train
    from fake_embedder import FakeEmbedder
    from rzjax.reward import RewardZero, RewardZeroConfig
    from rzjax.tasks.point_mass import PointMass

    assert jax.local_device_count() == 4, jax.devices()
    env = PointMass(physics="euler")
    cfg = RewardZeroConfig(resolution=16, interval=2)
    wrap = RewardZero.create(env, clip=FakeEmbedder(image_size=16), config=cfg).wrap_env_fn()
    seen = {}

    def progress(step, metrics):
        if any(k.startswith("episode/") for k in metrics):
            seen.update({k: float(v) for k, v in metrics.items()})
        else:
            seen.update({k: float(v) for k, v in metrics.items()})
            seen["last_step"] = step

    nf = functools.partial(ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=(16,),
                           value_hidden_layer_sizes=(16,))
    # per-device reset state has a per-device step counter and 2 envs per device
    wenv = wrap(env, episode_length=5)
    keys = jax.random.split(jax.random.PRNGKey(0), 8).reshape(4, 2, 2)
    st = jax.pmap(wenv.reset)(keys)
    assert st.info["rz_step"].shape == (4,), st.info["rz_step"].shape
    st = jax.pmap(wenv.step)(st, jnp.ones((4, 2, 2)))
    assert np.all(np.isfinite(np.asarray(st.reward)))
    _, params, _ = ppo_train.train(
        env, num_timesteps=640, num_envs=8, batch_size=4, num_minibatches=2, unroll_length=5,
        num_updates_per_batch=1, num_evals=3, episode_length=5, wrap_env_fn=wrap,
        network_factory=nf, run_evals=False, progress_fn=progress, log_training_metrics=True,
        training_metrics_steps=40, num_eval_envs=4, seed=1)
    leaves = jax.tree_util.tree_leaves(params)
    print(json.dumps({"devices": jax.local_device_count(), "last_step": seen["last_step"],
                      "finite": bool(all(np.all(np.isfinite(np.asarray(x))) for x in leaves)),
                      "has_zero": "episode/reward/zero" in seen,
                      "sps": seen.get("training/sps", 0.0)}))
""")


def test_ppo_with_reward_zero_on_4_fake_devices():
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") +
                        " --xla_force_host_platform_device_count=4").strip()
    env["JAX_PLATFORMS"] = "cpu"
    here = os.path.dirname(os.path.abspath(__file__))  # for fake_embedder
    env["PYTHONPATH"] = os.pathsep.join(p for p in (here, env.get("PYTHONPATH")) if p)
    proc = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["devices"] == 4
    assert result["last_step"] >= 640
    assert result["finite"] and result["has_zero"]
