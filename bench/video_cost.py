"""Cost of one rollout video (rzjax.videos): compile once, then seconds per video, on this host.

    python bench/video_cost.py --task push_cube --sizes 224 64 --episodes 3

An untrained policy of the task's PPO networks (costs the same as a trained one) films
``--episodes`` full episodes with the renderer the reward uses; the first call compiles, the
next ``--repeats`` are timed (rollout + frame tiling + MP4 writing through rzjax.atomic).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def main(argv=None) -> int:
    """Measure and print one JSON line per frame size."""
    from rzjax import xla_cpu

    xla_cpu.configure()
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="push_cube")
    p.add_argument("--sizes", type=int, nargs="+", default=[224])
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--repeats", type=int, default=2)
    args = p.parse_args(argv)
    import jax

    from rzjax import videos
    from rzjax.policy import make_policy_factory
    from rzjax.render import write_video
    from rzjax.tasks import make, ppo_config

    env = make(args.task)
    ppo = ppo_config(args.task)
    network_factory = ppo.network_factory()
    make_policy = make_policy_factory(network_factory, env.observation_size, env.action_size,
                                      ppo.normalize_observations)
    from brax.training.acme import running_statistics

    nets = network_factory(env.observation_size, env.action_size,
                           preprocess_observations_fn=running_statistics.normalize)
    key = jax.random.PRNGKey(0)
    params = (running_statistics.init_state(jax.ShapeDtypeStruct((env.observation_size,),
                                                                 jax.numpy.float32)),
              nets.policy_network.init(key), nets.value_network.init(key))
    for size in args.sizes:
        rollout = videos.make_rollout(env, make_policy, videos.reward_render_fn(env, size),
                                      args.episodes)
        t0 = time.perf_counter()
        jax.block_until_ready(rollout(params, key))
        first = time.perf_counter() - t0
        times = []
        with tempfile.TemporaryDirectory() as tmp:
            for i in range(args.repeats):
                t0 = time.perf_counter()
                frames = videos.video_frames(jax.device_get(rollout(params,
                                                                    jax.random.PRNGKey(i))))
                write_video(frames, os.path.join(tmp, f"v{i}.mp4"), fps=videos.video_fps(env))
                times.append(time.perf_counter() - t0)
        print(json.dumps({"task": args.task, "size": size, "episodes": args.episodes,
                          "frames_per_episode": int(frames.shape[0]),
                          "first_call_s": round(first, 1), "per_video_s": [round(t, 2)
                                                                             for t in times],
                          "backend": jax.default_backend(), "device": str(jax.devices()[0]),
                          "cpus": os.cpu_count(), "machine": platform.machine(),
                          "load": os.getloadavg(), "date": time.strftime("%Y-%m-%d")}),
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
