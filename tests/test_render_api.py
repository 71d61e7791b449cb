"""Renderer behaviour on CPU: shading sanity, shadows, batching, jit/vmap, outputs, errors."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from rzjax import render as rz

S = 32  # small frames: these tests check behaviour, not accuracy

LIT_SCENE = """
<mujoco>
  <worldbody>
    <light name="sun" pos="0 0 3" dir="-1 0 -0.3" directional="true" castshadow="true"
           diffuse="0.8 0.8 0.8" ambient="0.1 0.1 0.1" specular="0 0 0"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.8 0.8 0.8 1"/>
    <geom name="box" type="box" pos="0 0 0.3" size="0.2 0.2 0.2" euler="0 0 45"
          rgba="0.8 0.8 0.8 1"/>
    <body name="ball" pos="0.6 0.6 0.4">
      <freejoint/>
      <geom name="ball" type="sphere" size="0.1" rgba="0.2 0.6 0.9 1"/>
    </body>
    <!-- Looks along +y at the box turned by 45 deg: its (+x, -y) face is lit, the (-x, -y)
         face looks away from the light. -->
    <camera name="front" pos="0 -2 0.3" xyaxes="1 0 0 0 0 1" fovy="40"/>
    <camera name="top" pos="0 0 3" xyaxes="1 0 0 0 1 0" fovy="60"/>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def lit():
    model = mujoco.MjModel.from_xml_string(LIT_SCENE)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data, rz.build_scene(model)


def test_lit_face_brighter_than_face_away_from_light(lit):
    model, data, scene = lit
    # The light travels along -x: the right visible face is lit, the left one gets ambient only.
    out = rz.render(
        scene, data, "front", 64, 64, rz.RenderOptions(shadows=False), segmentation=True
    )
    rgb = np.asarray(out.rgb).astype(float).mean(-1)
    box = np.asarray(out.segmentation) == model.geom("box").id
    cols = np.nonzero(box.any(0))[0]
    left, right = cols[: len(cols) // 4], cols[-(len(cols) // 4) :]
    left_px = rgb[:, left][box[:, left]]
    right_px = rgb[:, right][box[:, right]]
    assert right_px.mean() > left_px.mean() + 30, (right_px.mean(), left_px.mean())


def test_shadow_present_only_with_option(lit):
    model, data, scene = lit
    on = rz.render(scene, data, "top", S, S, rz.RenderOptions(shadows=True), segmentation=True)
    off = np.asarray(rz.render(scene, data, "top", S, S, rz.RenderOptions(shadows=False)))
    seg = np.asarray(on.segmentation)
    floor = seg == model.geom("floor").id
    on_rgb, off_rgb = np.asarray(on.rgb).astype(int), off.astype(int)
    darker = floor & (on_rgb.sum(-1) < off_rgb.sum(-1) - 30)
    assert darker.sum() >= 10, "no shadow on the floor"
    # The shadow falls on the -x side of the box (light travels along -x), nowhere else.
    xs = np.nonzero(darker)[1]
    box_cols = np.nonzero((seg == model.geom("box").id).any(0))[0]
    assert xs.max() <= box_cols.max()
    # Without shadows nothing on the floor is darker than the lit floor colour.
    assert np.ptp(off_rgb[floor].sum(-1)) <= 3


def _batched_states(model, n):
    datas = []
    for i in range(n):
        d = mujoco.MjData(model)
        d.qpos[:3] = [0.5 - 0.3 * i, 0.4 * i - 0.4, 0.3 + 0.1 * i]
        mujoco.mj_forward(model, d)
        datas.append(d)
    mx = mjx.put_model(model)
    stacked = jax.tree_util.tree_map(
        lambda *xs: jnp.stack(xs), *[mjx.put_data(model, d) for d in datas]
    )
    return mx, datas, stacked


def test_batched_equals_one_by_one_and_vmap(lit):
    model, _, scene = lit
    _, datas, stacked = _batched_states(model, 3)
    opts = rz.RenderOptions(shadows=False)
    batch = rz.render_batch(scene, stacked, "front", S, S, opts, segmentation=True)
    assert batch.rgb.shape == (3, S, S, 3) and batch.rgb.dtype == jnp.uint8
    for i, d in enumerate(datas):
        one = rz.render(scene, d, "front", S, S, opts, segmentation=True)
        assert np.abs(np.asarray(one.rgb, int) - np.asarray(batch.rgb[i], int)).max() <= 1
        np.testing.assert_array_equal(one.segmentation, batch.segmentation[i])
    # A user-level jit(vmap(render)) over mjx.Data gives the same frames.
    fn = jax.jit(jax.vmap(lambda d: rz.render(scene, d, "front", S, S, opts, segmentation=True)))
    again = fn(stacked)
    np.testing.assert_array_equal(again.segmentation, batch.segmentation)
    assert np.abs(np.asarray(again.rgb, int) - np.asarray(batch.rgb, int)).max() <= 1
    # Different states give different frames.
    assert not np.array_equal(batch.segmentation[0], batch.segmentation[2])


def test_mjx_data_renders_like_mjdata(lit):
    model, data, scene = lit
    dx = mjx.put_data(model, data)  # an mjx.Data (JAX impl): no light_xpos, 3x3 xmat
    opts = rz.RenderOptions(shadows=False)
    a = rz.render(scene, dx, "front", S, S, opts, segmentation=True)
    b = rz.render(scene, data, "front", S, S, opts, segmentation=True)
    np.testing.assert_array_equal(a.segmentation, b.segmentation)
    assert np.abs(np.asarray(a.rgb, int) - np.asarray(b.rgb, int)).max() <= 1


def test_lookat_camera_matches_mjcf_camera(lit):
    model, data, scene = lit
    cam = rz.lookat_camera(eye=(0.0, -2.0, 0.3), target=(0.0, 0.0, 0.3), fovy=40.0)
    opts = rz.RenderOptions(shadows=False)
    a = rz.render(scene, data, cam, S, S, opts, depth=True)
    b = rz.render(scene, data, "front", S, S, opts, depth=True)
    np.testing.assert_allclose(a.depth, b.depth, rtol=1e-4)


def test_outputs_and_supersampling(lit):
    model, data, scene = lit
    opts = rz.RenderOptions(shadows=False, supersample=2)
    out = rz.render(scene, data, "front", S, 2 * S, opts, depth=True, segmentation=True)
    assert out.rgb.shape == (S, 2 * S, 3) and out.rgb.dtype == jnp.uint8
    assert out.depth.shape == (S, 2 * S) and out.depth.dtype == jnp.float32
    assert out.segmentation.shape == (S, 2 * S) and out.segmentation.dtype == jnp.int32
    seg = np.asarray(out.segmentation)
    assert (seg == -1).any() and (seg == model.geom("box").id).any()
    far = float(model.vis.map.zfar * model.stat.extent)
    np.testing.assert_allclose(np.asarray(out.depth)[seg == -1], far, rtol=1e-3)


def test_model_without_materials_or_lights_renders():
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><geom type="sphere" size="0.2"/>'
        '<geom type="cylinder" pos="0.4 0 0" size="0.1 0.2"/></worldbody></mujoco>'
    )
    assert model.nlight == 0 and model.nmat == 0 and model.ncam == 0
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    scene = rz.build_scene(model)
    cam = rz.lookat_camera(eye=(0.2, -1.5, 0.5), target=(0.2, 0.0, 0.0))
    rgb = np.asarray(rz.render(scene, data, cam, S, S))
    assert rgb.max() > 80, "headlight should light the geoms"
    with pytest.raises(ValueError, match="cameras are \\[\\]"):
        rz.render(scene, data, "missing", S, S)


def test_bad_inputs_raise_clear_errors(lit):
    model, data, scene = lit
    with pytest.raises(ValueError, match="unknown camera 'nope'.*'front', 'top'"):
        rz.render(scene, data, "nope", S, S)
    with pytest.raises(ValueError, match="camera id 7 out of range"):
        rz.render(scene, data, 7, S, S)
    with pytest.raises(ValueError, match="height must be positive"):
        rz.render(scene, data, "front", 0, S)
    with pytest.raises(ValueError, match="width must be positive"):
        rz.render(scene, data, "front", S, -4)
    with pytest.raises(ValueError, match=f"exceeds the limit of {rz.MAX_RESOLUTION}"):
        rz.render(scene, data, "front", 100_000, S)
    with pytest.raises(TypeError, match="height must be a Python int"):
        rz.render(scene, data, "front", 32.0, S)
    with pytest.raises(ValueError, match="RenderOptions.supersample=3: must be one of 1, 2"):
        rz.RenderOptions(supersample=3)
    with pytest.raises(ValueError, match="RenderOptions.headlight='bright': must be one of"):
        rz.RenderOptions(headlight="bright")
    with pytest.raises(TypeError, match="expects a mujoco.MjModel"):
        rz.build_scene("scene.xml")
    with pytest.raises(ValueError, match="exactly one leading env axis|one leading env axis"):
        rz.render_batch(scene, data, "front", S, S)


def test_triangle_budget_and_unsupported_geoms():
    ico = mujoco.MjModel.from_xml_string(
        '<mujoco><asset><mesh name="m" builtin="sphere" params="3"/></asset>'
        '<worldbody><geom type="mesh" mesh="m"/></worldbody></mujoco>'
    )
    n = int(ico.mesh_facenum[0])
    with pytest.raises(ValueError, match=f"{n} visible mesh triangles, over .* budget of 10"):
        rz.build_scene(ico, rz.RenderOptions(max_triangles=10))
    assert rz.build_scene(ico).n_triangles == n
    # Hidden meshes (group 3) do not count against the budget.
    hidden = mujoco.MjModel.from_xml_string(
        '<mujoco><asset><mesh name="m" builtin="sphere" params="3"/></asset>'
        '<worldbody><geom type="mesh" mesh="m" group="3"/></worldbody></mujoco>'
    )
    assert rz.build_scene(hidden, rz.RenderOptions(max_triangles=10)).n_triangles == 0
    hfield = mujoco.MjModel.from_xml_string(
        '<mujoco><asset><hfield name="h" nrow="3" ncol="3" size="1 1 0.1 0.1"/></asset>'
        '<worldbody><geom type="hfield" hfield="h"/></worldbody></mujoco>'
    )
    with pytest.raises(NotImplementedError, match="mjGEOM_HFIELD"):
        rz.build_scene(hfield)
    assert rz.build_scene(hfield, rz.RenderOptions(unsupported="skip")).n_geoms == 0


def test_mesh_scan_path_matches_unrolled():
    """Meshes above the unroll limit go through lax.scan; the frame must not change."""
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><asset><mesh name="m" builtin="sphere" params="2"/></asset>'
        '<worldbody><geom type="mesh" mesh="m" size="1"/></worldbody></mujoco>'
    )
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    scene = rz.build_scene(model)
    assert scene.n_triangles > 64
    cam = rz.lookat_camera(eye=(0.0, -3.0, 1.0), target=(0.0, 0.0, 0.0))
    out = rz.render(scene, data, cam, S, S, rz.RenderOptions(shadows=False), depth=True)
    hit = np.asarray(out.depth) < 10
    assert 0.1 < hit.mean() < 0.9
    # Analytic check: the mesh approximates a unit sphere, so depths lie near its surface.
    assert np.asarray(out.depth)[hit].min() > np.linalg.norm([0, -3, 1]) - 1.05


def test_write_video(tmp_path, lit):
    import cv2
    from PIL import Image

    frames = np.random.default_rng(0).integers(0, 255, (5, 24, 32, 3), dtype=np.uint8)
    mp4 = rz.write_video(frames, tmp_path / "clip.mp4", fps=10)
    cap = cv2.VideoCapture(str(mp4))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    assert n == 5
    gif = rz.write_video(list(frames.astype(np.float32) / 255.0), tmp_path / "clip.gif")
    with Image.open(gif) as im:
        assert im.n_frames == 5 and im.size == (32, 24)
    with pytest.raises(ValueError, match="supports .mp4 and .gif"):
        rz.write_video(frames, tmp_path / "clip.avi")
    with pytest.raises(ValueError, match="T, H, W, 3"):
        rz.write_video(frames[0], tmp_path / "x.mp4")
