"""In-graph batched renderer for MuJoCo/MJX scenes, pure JAX (see docs/render.md)."""

from rzjax.render.camera import Camera, check_resolution, lookat_camera
from rzjax.render.options import MAX_RESOLUTION, RenderOptions
from rzjax.render.render import RenderOutput, render, render_batch
from rzjax.render.scene import Scene, build_scene
from rzjax.render.video import write_video

__all__ = [
    "MAX_RESOLUTION",
    "Camera",
    "RenderOptions",
    "RenderOutput",
    "Scene",
    "build_scene",
    "check_resolution",
    "lookat_camera",
    "render",
    "render_batch",
    "write_video",
]
