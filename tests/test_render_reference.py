"""The JAX renderer against mujoco.Renderer: segmentation and depth agreement per pixel.

Needs an OpenGL context for mujoco.Renderer (CI: MUJOCO_GL=osmesa); skipped with the reason
when none can be created. Shadows are off here: they change neither depth nor segmentation
and compiling the shadow pass would only cost CI time.
"""

from __future__ import annotations

import importlib.resources
import os

import mujoco
import numpy as np
import pytest

from rzjax.render import RenderOptions
from rzjax.render.reference import compare_to_mujoco

SIZE = 96  # 96x96: small enough for CI, fine enough that 2% of pixels is a real tolerance
OPTIONS = RenderOptions(shadows=False)
PRIMITIVES = importlib.resources.files("rzjax.assets") / "scenes" / "primitives.xml"


@pytest.fixture(scope="module")
def gl_context():
    """Skip unless mujoco.Renderer can create a GL context."""
    try:
        model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
        mujoco.Renderer(model, 8, 8).close()
    except Exception as e:  # noqa: BLE001 - any GL failure means "no reference renderer"
        pytest.skip(
            f"mujoco.Renderer cannot create a GL context (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}"
            f"; install libosmesa6 and set MUJOCO_GL=osmesa): {e}"
        )


def check_against_mujoco(
    mj_model, camera, mj_data=None, size=SIZE, options=OPTIONS, allow_ties=False
):
    """Assert >= 98% segmentation agreement and depth within 1% of MuJoCo's renderer.

    `allow_ties` also counts pixels where both renderers see coincident surfaces of two geoms
    (ids differ, depths agree within 0.1%) as agreeing; task scenes build hollow boxes from
    overlapping walls whose coplanar faces z-fight in MuJoCo.

    Depth is compared where both renderers hit the same geom: the 99th percentile of the
    relative error and its maximum away from silhouettes must be <= 1% (on silhouettes MuJoCo
    draws curved geoms as tessellated meshes).
    """
    c = compare_to_mujoco(mj_model, camera, size, size, mj_data, options)
    where = f"camera {camera!r}"
    agreement = c.segmentation_agreement_ties if allow_ties else c.segmentation_agreement
    assert agreement >= 0.98, f"{where}: segmentation {c.segmentation_agreement} ({agreement})"
    assert c.same_geom_pixels > 0.2 * size * size, f"{where}: too few geom pixels to compare"
    assert c.depth_rel_err_p99 <= 0.01, f"{where}: depth p99 rel. error {c.depth_rel_err_p99}"
    assert c.depth_rel_err_interior_max <= 0.01, (
        f"{where}: interior depth rel. error {c.depth_rel_err_interior_max}"
    )
    return c


@pytest.fixture(scope="module")
def primitives():
    return mujoco.MjModel.from_xml_path(str(PRIMITIVES))


@pytest.mark.parametrize("camera", ["front", "top", "side"])
def test_primitives_scene_matches_mujoco(gl_context, primitives, camera):
    c = check_against_mujoco(primitives, camera)
    if camera == "front":
        # Every geom type is in view, and the hidden geoms (group 3, alpha 0) are not drawn.
        seen = {int(primitives.geom_type[g]) for g in np.unique(c.ours.segmentation) if g >= 0}
        assert seen == {0, 2, 3, 4, 5, 6, 7}, seen
        ids = set(np.unique(np.asarray(c.ours.segmentation)).tolist())
        for hidden in ("collision_only", "invisible"):
            assert primitives.geom(hidden).id not in ids


def test_primitives_moved_state_matches_mujoco(gl_context, primitives):
    """Poses come from the data: move the free body and tilt it."""
    data = mujoco.MjData(primitives)
    qadr = primitives.jnt_qposadr[primitives.body("mover").jntadr[0]]
    data.qpos[qadr : qadr + 7] = [0.1, -0.2, 0.3, 0.9, 0.2, 0.3, 0.2]
    mujoco.mj_normalizeQuat(primitives, data.qpos)
    check_against_mujoco(primitives, "front", data)


def _task_names() -> list[str]:
    try:
        from rzjax import tasks
    except ImportError:
        return []
    from rzjax.tasks.base import MjxTask

    return tasks.names(MjxTask)


@pytest.mark.parametrize("name", _task_names())
def test_task_scene_matches_mujoco(gl_context, name):
    from rzjax import tasks

    try:
        task = tasks.make(name)
    except ModuleNotFoundError as e:
        pytest.skip(f"task {name!r} is registered but not implemented yet: {e}")
    model = task.mj_model
    data = mujoco.MjData(model)
    if model.nkey:
        mujoco.mj_resetDataKeyframe(model, data, 0)
    c = check_against_mujoco(model, task.camera, data, allow_ties=True)
    assert c.segmentation_agreement >= 0.95, c.segmentation_agreement  # even without ties
