"""`render` / `render_batch`: camera rays -> nearest hits -> shaded uint8 frames, pure JAX."""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from rzjax.render import raycast, shading
from rzjax.render.camera import Camera, check_resolution, pixel_grid, resolve_camera
from rzjax.render.options import RenderOptions
from rzjax.render.scene import Scene


class RenderOutput(NamedTuple):
    """Frame outputs: rgb uint8[..., H, W, 3]; depth f32[..., H, W] (distance along the camera
    axis, the far clip where nothing is hit) and segmentation int32[..., H, W] (model geom id,
    -1 for background), each None unless asked for."""

    rgb: jax.Array
    depth: jax.Array | None
    segmentation: jax.Array | None


def _frame_inputs(scene: Scene, data, cam) -> dict:
    """The few `data` fields one frame needs, already restricted to visible geoms."""
    frame = {
        "xpos": jnp.asarray(data.geom_xpos)[..., scene.geom_ids, :],
        "xmat": jnp.reshape(jnp.asarray(data.geom_xmat), data.geom_xpos.shape[:-1] + (3, 3))[
            ..., scene.geom_ids, :, :
        ],
    }
    if scene.light_types:
        xpos = jnp.asarray(data.xpos)
        frame["body_xpos"] = xpos
        frame["body_xmat"] = jnp.reshape(jnp.asarray(data.xmat), xpos.shape[:-1] + (3, 3))
    if not isinstance(cam, Camera):
        cam_xpos = jnp.asarray(data.cam_xpos)
        frame["cam_pos"] = cam_xpos[..., cam, :]
        frame["cam_rot"] = jnp.reshape(jnp.asarray(data.cam_xmat), cam_xpos.shape[:-1] + (3, 3))[
            ..., cam, :, :
        ]
    return frame


def _render_frame(scene, frame, camera, fovy, height, width, options, depth, segmentation):
    if camera is None:
        cam_pos, cam_rot = frame["cam_pos"], frame["cam_rot"]
    else:
        cam_pos, cam_rot = camera.pos, camera.xmat
    ss = options.supersample
    u, v = pixel_grid(height, width, fovy, ss)
    u, v = u[None, :], v[:, None]
    xpos, xmat = frame["xpos"], frame["xmat"]
    # The hits are materialised: shading reads them in many places (gathers by hit id).
    key = raycast.materialize(
        raycast.cast_primary, cam_pos[0], scene, xpos, xmat, cam_pos, cam_rot, u, v
    )
    t, prim = raycast.decode_key(scene, key)
    lights = (jnp.zeros((0, 3)), jnp.zeros((0, 3)))
    if scene.light_types:
        lights = shading.light_world(scene, frame["body_xpos"], frame["body_xmat"])
    rgb = shading.shade(scene, options, xpos, xmat, lights, cam_pos, cam_rot, u, v, t, prim)
    if ss > 1:
        rgb = rgb.reshape(height, ss, width, ss, 3).mean(axis=(1, 3))
        t, prim = t[::ss, ::ss], prim[::ss, ::ss]
    rgb = jnp.round(rgb * 255.0).astype(jnp.uint8)
    if not (depth or segmentation):
        return rgb
    seg = None
    if segmentation:
        seg = jnp.where(prim >= 0, scene.geom_ids[shading.hit_geom(scene, prim)], -1)
    return RenderOutput(rgb, t if depth else None, seg)


_STATIC = ("height", "width", "options", "depth", "segmentation")


@functools.partial(jax.jit, static_argnames=_STATIC)
def _render_one(scene, frame, camera, fovy, height, width, options, depth, segmentation):
    return _render_frame(scene, frame, camera, fovy, height, width, options, depth, segmentation)


@functools.partial(jax.jit, static_argnames=_STATIC)
def _render_many(scene, frame, camera, fovy, height, width, options, depth, segmentation):
    fn = functools.partial(
        _render_frame,
        height=height,
        width=width,
        options=options,
        depth=depth,
        segmentation=segmentation,
    )
    return jax.vmap(fn, in_axes=(None, 0, None, None))(scene, frame, camera, fovy)


def _prepare(scene, data, camera, height, width, options):
    if not isinstance(scene, Scene):
        raise TypeError(f"render expects a Scene from build_scene, got {type(scene).__name__}")
    if not isinstance(options, RenderOptions):
        raise TypeError(f"options must be a RenderOptions, got {type(options).__name__}")
    check_resolution(height, width)
    cam = resolve_camera(camera, scene.camera_names)
    frame = _frame_inputs(scene, data, cam)
    if isinstance(cam, Camera):
        return frame, cam, cam.fovy
    return frame, None, scene.cam_fovy[cam]


def render(
    scene: Scene,
    data,
    camera,
    height: int,
    width: int,
    options: RenderOptions = RenderOptions(),
    *,
    depth: bool = False,
    segmentation: bool = False,
):
    """Render one frame of `data` (an mjx.Data or mujoco.MjData) from `camera` (MJCF camera
    name or id, or a `Camera`): uint8[H, W, 3], or a `RenderOutput` when depth/segmentation."""
    frame, cam, fovy = _prepare(scene, data, camera, height, width, options)
    return _render_one(scene, frame, cam, fovy, height, width, options, depth, segmentation)


def render_batch(
    scene: Scene,
    data,
    camera,
    height: int,
    width: int,
    options: RenderOptions = RenderOptions(),
    *,
    depth: bool = False,
    segmentation: bool = False,
):
    """`render` for data with a leading env axis: uint8[N, H, W, 3] (or a batched RenderOutput).
    A `Camera` is shared by all envs; an MJCF camera is read from each env's data."""
    frame, cam, fovy = _prepare(scene, data, camera, height, width, options)
    if cam is None and frame["cam_pos"].ndim != 2:
        raise ValueError("render_batch expects data with exactly one leading env axis")
    if frame["xpos"].ndim != 3:
        raise ValueError(
            f"render_batch expects data with one leading env axis; geom_xpos has shape "
            f"{tuple(data.geom_xpos.shape)}"
        )
    return _render_many(scene, frame, cam, fovy, height, width, options, depth, segmentation)
