"""Pinhole cameras in MuJoCo's convention: the camera looks along its -z axis, y is up."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from rzjax.render.options import MAX_RESOLUTION


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Camera:
    """A camera pose: `pos[3]`, `xmat[3, 3]` (columns = camera x, y, z axes in world),
    `fovy` (vertical field of view, degrees)."""

    pos: jax.Array
    xmat: jax.Array
    fovy: jax.Array


def lookat_camera(eye, target, up=(0.0, 0.0, 1.0), fovy=45.0) -> Camera:
    """A `Camera` at `eye` looking at `target`, with `up` projected to the image's up axis."""
    eye = jnp.asarray(eye, jnp.float32)
    target = jnp.asarray(target, jnp.float32)
    up = jnp.asarray(up, jnp.float32)
    back = eye - target
    back = back / jnp.linalg.norm(back)
    right = jnp.cross(up, back)
    right = right / jnp.linalg.norm(right)
    cam_up = jnp.cross(back, right)
    return Camera(
        pos=eye, xmat=jnp.stack([right, cam_up, back], axis=1), fovy=jnp.asarray(fovy, jnp.float32)
    )


def check_resolution(height, width) -> None:
    """Raise a clear error for non-integer, non-positive or huge image sizes."""
    for name, v in (("height", height), ("width", width)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer):
            raise TypeError(f"render {name} must be a Python int, got {v!r}")
        if v <= 0:
            raise ValueError(f"render {name} must be positive, got {v}")
        if v > MAX_RESOLUTION:
            raise ValueError(
                f"render {name}={v} exceeds the limit of {MAX_RESOLUTION} pixels per side "
                "(rzjax.render.options.MAX_RESOLUTION)"
            )


def resolve_camera(camera, camera_names: tuple[str, ...]) -> int | Camera:
    """Map an MJCF camera name or id to its index; pass a `Camera` through."""
    if isinstance(camera, Camera):
        return camera
    if isinstance(camera, str):
        if camera not in camera_names:
            raise ValueError(
                f"unknown camera {camera!r}; the model's cameras are {list(camera_names)}"
                " (or pass a rzjax.render.Camera, e.g. from lookat_camera)"
            )
        return camera_names.index(camera)
    if isinstance(camera, int | np.integer) and not isinstance(camera, bool):
        if not 0 <= camera < len(camera_names):
            raise ValueError(
                f"camera id {camera} out of range; the model has {len(camera_names)} cameras "
                f"{list(camera_names)}"
            )
        return int(camera)
    raise TypeError(f"camera must be a name, an id or a rzjax.render.Camera, got {camera!r}")


def camera_from_data(scene, data_cam_xpos, data_cam_xmat, cam_id: int) -> Camera:
    """The pose of MJCF camera `cam_id` in this frame's data."""
    return Camera(
        pos=data_cam_xpos[cam_id],
        xmat=data_cam_xmat[cam_id].reshape(3, 3),
        fovy=scene.cam_fovy[cam_id],
    )


def pixel_grid(height: int, width: int, fovy, supersample: int):
    """Camera-frame ray slopes (u right, v up) for every (sub)pixel centre: u[W'], v[H'].

    The ray through a pixel is u * x_cam + v * y_cam - z_cam, so its parameter t equals the
    distance along the camera's viewing axis (MuJoCo's depth).
    """
    tan_y = jnp.tan(0.5 * jnp.deg2rad(fovy))
    tan_x = tan_y * (width / height)
    n_w, n_h = width * supersample, height * supersample
    cols = (jnp.arange(n_w, dtype=jnp.float32) + 0.5) / n_w
    rows = (jnp.arange(n_h, dtype=jnp.float32) + 0.5) / n_h
    u = (2.0 * cols - 1.0) * tan_x
    v = (1.0 - 2.0 * rows) * tan_y  # image row 0 is the top
    return u, v
