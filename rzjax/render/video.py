"""Write a stack of frames to MP4 (OpenCV, mp4v) or GIF (Pillow) on the host."""

from __future__ import annotations

import pathlib

import numpy as np

from rzjax.atomic import atomic_path


def _as_frames(frames) -> np.ndarray:
    arr = (
        np.asarray(frames)
        if not isinstance(frames, list | tuple)
        else np.stack([np.asarray(f) for f in frames])
    )
    if arr.ndim != 4 or arr.shape[-1] != 3 or arr.shape[0] == 0:
        raise ValueError(
            f"write_video expects a non-empty [T, H, W, 3] stack (or list of [H, W, 3] frames), "
            f"got shape {arr.shape}"
        )
    if arr.dtype != np.uint8:
        if np.issubdtype(arr.dtype, np.floating):
            arr = np.round(np.clip(arr, 0.0, 1.0) * 255.0)
        arr = arr.astype(np.uint8)
    return arr


def write_video(frames, path, fps: int = 20) -> pathlib.Path:
    """Write frames (uint8 or float in [0, 1], RGB) to `path`: .mp4 via OpenCV's mp4v codec,
    .gif via Pillow (OpenCV cannot write GIF). Returns the path (host)."""
    path = pathlib.Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise ValueError(f"write_video supports .mp4 and .gif, got {path.name!r}")
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    arr = _as_frames(frames)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:  # a reader never sees half a video; a link is replaced
        if suffix == ".gif":
            from PIL import Image

            images = [Image.fromarray(f) for f in arr]
            images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                           duration=int(round(1000 / fps)), loop=0)
        else:
            _write_mp4(arr, tmp, fps, path)
    return path


def _write_mp4(arr: np.ndarray, tmp: str, fps: int, path: pathlib.Path) -> None:
    import cv2

    h, w = arr.shape[1:3]
    writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
    if not writer.isOpened():
        raise RuntimeError(f"OpenCV could not open an mp4v writer for {path}")
    try:
        for f in arr:
            writer.write(np.ascontiguousarray(f[..., ::-1]))  # OpenCV wants BGR
    finally:
        writer.release()
