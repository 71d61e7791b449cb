"""``VideoRecorder``: rollout videos of the policy while it trains (a ``Callback``).

At the end of training by default, and after every ``every``-th epoch on request, it films
``episodes`` episodes of the deterministic policy with the renderer the reward uses
(``rzjax.videos``) and writes ``<out_dir>/videos/step<step:012d>.mp4``. Every video is listed in
``videos/videos.json`` (step, file, per-episode success and return, seconds it took) and shown in
TensorBoard under ``videos/`` (a strip of the first, middle and last frame of each episode, and
the file's path as text). All files go through ``rzjax.atomic``.
"""

from __future__ import annotations

import inspect
import os
import time
from typing import Any

import numpy as np

from rzjax import atomic
from rzjax.experiment import Callback, RunInfo, TrainResult

__all__ = ["VIDEO_DEFAULTS", "VideoRecorder"]


class VideoRecorder(Callback):
    """Films the policy: at the end (``final``) and after every ``every``-th epoch (0: never).

    ``size`` is the frame side (default: the reward's resolution, else
    ``rzjax.videos.DEFAULT_SIZE``); ``tensorboard`` logs a frame strip per video into
    ``<out_dir>/tb``.
    """

    def __init__(self, out_dir: str, *, every: int = 0, final: bool = True, episodes: int = 3,
                 size: int | None = None, seed: int = 0, tensorboard: bool = True):
        for name, value, low in (("every", every, 0), ("episodes", episodes, 1)):
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"VideoRecorder {name}={value!r} must be an int >= {low}")
        if size is not None and (isinstance(size, bool) or not isinstance(size, int)
                                 or size < 8):
            raise ValueError(f"VideoRecorder size={size!r} must be None or an int >= 8")
        self.out_dir = os.path.abspath(out_dir)
        self.every, self.final, self.episodes, self.size = every, final, episodes, size
        self.seed, self.tensorboard = seed, tensorboard
        self.videos: list[dict[str, Any]] = []  # what videos/videos.json lists
        self._rollout = None
        self._fps = 20
        self._epochs = 0
        self._last_step = -1
        self._tb = None

    @property
    def folder(self) -> str:
        """``<out_dir>/videos``."""
        return os.path.join(self.out_dir, "videos")

    def on_start(self, run: RunInfo) -> None:
        """Build the jitted rollout (compiled at the first video)."""
        from rzjax import videos
        from rzjax.policy import make_policy_factory

        size, shadows = videos.frame_settings(run.config.reward, self.size)
        make_policy = make_policy_factory(run.network_factory, run.env.observation_size,
                                          run.env.action_size,
                                          run.config.ppo.normalize_observations)
        render = videos.reward_render_fn(run.env, size, shadows)
        self._rollout = videos.make_rollout(run.env, make_policy, render, self.episodes,
                                            run.episode_length)
        self._fps = videos.video_fps(run.env)
        index = os.path.join(self.folder, "videos.json")
        if os.path.isfile(index) and run.start_step > 0:  # resumed: keep the earlier videos
            import json

            with open(index, encoding="utf-8") as f:
                self.videos = [v for v in json.load(f) if v["step"] <= run.start_step]

    def on_params(self, step: int, params: Any) -> None:
        """Film every ``every``-th epoch's parameters."""
        self._epochs += 1
        if self.every and self._epochs % self.every == 0:
            self.record(step, params)

    def on_end(self, result: TrainResult) -> None:
        """Film the final parameters (unless that step is filmed already)."""
        if self.final and result.metrics:
            step = int(max(r["step"] for r in result.metrics))
            if step != self._last_step:
                self.record(step, result.params)
        if self._tb is not None:
            self._tb.close()

    def record(self, step: int, params: Any) -> str:
        """Film ``params`` now as the video of ``step``; returns the file's path."""
        import jax

        from rzjax import videos
        from rzjax.render import write_video

        t0 = time.time()
        rollout = jax.device_get(self._rollout(params, jax.random.PRNGKey(self.seed)))
        frames = videos.video_frames(rollout)
        os.makedirs(self.folder, exist_ok=True)
        path = os.path.join(self.folder, f"step{step:012d}.mp4")
        write_video(frames, path, fps=self._fps)
        success = np.asarray(rollout.success) > 0.5
        entry = {"step": int(step), "file": os.path.relpath(path, self.out_dir),
                 "episodes": self.episodes, "frame_size": list(np.shape(rollout.frames)[2:4]),
                 "success_once": success.any(axis=0).astype(float).tolist(),
                 "return": np.asarray(rollout.reward).sum(axis=0).astype(float).tolist(),
                 "seconds": round(time.time() - t0, 3)}
        self.videos = [v for v in self.videos if v["step"] != step] + [entry]
        atomic.write_json(os.path.join(self.folder, "videos.json"), self.videos)
        self._last_step = step
        if self.tensorboard:
            self._log_tensorboard(step, frames, entry["file"])
        return path

    def _log_tensorboard(self, step: int, frames: np.ndarray, file: str) -> None:
        if self._tb is None:
            from tensorboardX import SummaryWriter

            self._tb = SummaryWriter(os.path.join(self.out_dir, "tb"))
        picks = sorted({0, len(frames) // 2, len(frames) - 1})
        strip = np.concatenate([frames[i] for i in picks], axis=0)  # first / middle / last
        self._tb.add_image("videos/frames", strip, step, dataformats="HWC")
        self._tb.add_text("videos/file", file, step)
        self._tb.flush()


VIDEO_DEFAULTS = {name: p.default for name, p in
                  inspect.signature(VideoRecorder.__init__).parameters.items()
                  if p.default is not p.empty}  # every, final, episodes, size, seed, ...
