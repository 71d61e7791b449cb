"""Compare the JAX renderer with MuJoCo's own OpenGL renderer (host, needs a GL context)."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from rzjax.render.options import RenderOptions
from rzjax.render.render import render
from rzjax.render.scene import build_scene


@dataclasses.dataclass(frozen=True)
class Comparison:
    """Per-pixel agreement of one frame with mujoco.Renderer."""

    segmentation_agreement: float  # fraction of pixels with the same geom id (or both background)
    # Same, also counting pixels where the ids differ but both depths agree within 0.1 %:
    # coincident (coplanar, overlapping) surfaces, where either id is right and MuJoCo's
    # choice depends on its depth-buffer rounding.
    segmentation_agreement_ties: float
    depth_rel_err_max: float  # over pixels where both hit the same geom
    depth_rel_err_interior_max: float  # same, away from silhouettes (3x3 neighbourhood one geom)
    depth_rel_err_p99: float
    depth_rel_err_mean: float
    same_geom_pixels: int
    ours: object  # RenderOutput
    mujoco_rgb: np.ndarray
    mujoco_depth: np.ndarray
    mujoco_segmentation: np.ndarray  # geom id per pixel, -1 elsewhere


def _uniform_3x3(seg: np.ndarray) -> np.ndarray:
    """True where all 8 neighbours have the same id (MuJoCo tessellates curved silhouettes)."""
    pad = np.pad(seg, 1, mode="edge")
    same = np.ones(seg.shape, bool)
    h, w = seg.shape
    for dy in range(3):
        for dx in range(3):
            same &= pad[dy : dy + h, dx : dx + w] == seg
    return same


def mujoco_reference(mj_model, mj_data, camera, height, width):
    """(rgb, depth, geom-id segmentation) from mujoco.Renderer; raises if no GL context."""
    renderer = mujoco.Renderer(mj_model, height, width)
    try:
        renderer.update_scene(mj_data, camera)
        rgb = renderer.render().copy()
        renderer.enable_depth_rendering()
        renderer.update_scene(mj_data, camera)
        depth = renderer.render().copy()
        renderer.disable_depth_rendering()
        renderer.enable_segmentation_rendering()
        renderer.update_scene(mj_data, camera)
        seg = renderer.render().copy()
    finally:
        renderer.close()
    geom = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)
    return rgb, depth, geom.astype(np.int32)


def compare_to_mujoco(
    mj_model: mujoco.MjModel,
    camera: str | int,
    height: int = 96,
    width: int = 96,
    mj_data: mujoco.MjData | None = None,
    options: RenderOptions = RenderOptions(),
) -> Comparison:
    """Render `camera` with both renderers (after mj_forward) and measure their agreement."""
    if mj_data is None:
        mj_data = mujoco.MjData(mj_model)
    mujoco.mj_forward(mj_model, mj_data)
    mj_rgb, mj_depth, mj_seg = mujoco_reference(mj_model, mj_data, camera, height, width)
    scene = build_scene(mj_model, options)
    ours = render(scene, mj_data, camera, height, width, options, depth=True, segmentation=True)
    seg = np.asarray(ours.segmentation)
    depth = np.asarray(ours.depth)
    agree = float(np.mean(seg == mj_seg))
    hit_both = (seg >= 0) & (mj_seg >= 0)
    tie = hit_both & (np.abs(depth - mj_depth) <= 1e-3 * np.maximum(mj_depth, 1e-6))
    agree_ties = float(np.mean((seg == mj_seg) | tie))
    same = (seg == mj_seg) & (seg >= 0)
    rel = np.abs(depth[same] - mj_depth[same]) / np.maximum(mj_depth[same], 1e-6)
    interior = same & _uniform_3x3(seg) & _uniform_3x3(mj_seg)
    rel_in = np.abs(depth[interior] - mj_depth[interior]) / np.maximum(mj_depth[interior], 1e-6)
    rel = rel if rel.size else np.zeros(1)
    rel_in = rel_in if rel_in.size else np.zeros(1)
    return Comparison(
        segmentation_agreement=agree,
        segmentation_agreement_ties=agree_ties,
        depth_rel_err_max=float(rel.max()),
        depth_rel_err_interior_max=float(rel_in.max()),
        depth_rel_err_p99=float(np.percentile(rel, 99)),
        depth_rel_err_mean=float(rel.mean()),
        same_geom_pixels=int(same.sum()),
        ours=ours,
        mujoco_rgb=mj_rgb,
        mujoco_depth=mj_depth,
        mujoco_segmentation=mj_seg,
    )
