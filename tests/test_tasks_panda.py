"""The Panda model (built from example-robot-data, cached), its controller, IK and the scene."""

from __future__ import annotations

import importlib.util
import math
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from rzjax.tasks import cache, scene
from rzjax.tasks.panda import mjcf, robot
from rzjax.tasks.panda.cartesian import TOP_DOWN, cartesian_action
from rzjax.tasks.panda.pose import down_mat

LIMITS = [
    (-2.8973, 2.8973),
    (-1.7628, 1.7628),
    (-2.8973, 2.8973),
    (-3.0718, -0.0698),
    (-2.8973, 2.8973),
    (-0.0175, 3.7525),
    (-2.8973, 2.8973),
    (0.0, 0.04),
    (0.0, 0.04),
]


@pytest.fixture(scope="module")
def model():
    spec = mjcf.new_panda_spec()
    scene.add_table_scene(spec)
    scene.add_camera(spec, "cam", (0.6, 0.7, 0.6), (0.0, 0.0, 0.35), 1.0)
    return spec.compile()


def test_model_matches_maniskill(model):
    m = model
    idx = robot.PandaIndices.from_model(m)
    assert m.nq == 9 and m.nu == 9
    for j, name in enumerate(robot.JOINTS):
        np.testing.assert_allclose(m.jnt_range[m.joint(name).id], LIMITS[j], atol=1e-4)
    for b in range(1, m.nbody):  # every robot body is gravity-compensated
        assert m.body_gravcomp[b] == 1.0
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], 1000.0)
    np.testing.assert_allclose(m.actuator_biasprm[:, 1:3], [[-1000.0, -100.0]] * 9)
    np.testing.assert_allclose(m.actuator_forcerange, [[-100.0, 100.0]] * 9)
    np.testing.assert_allclose(m.site_pos[idx.tcp_site], [0, 0, robot.TCP_OFFSET])
    assert m.nmesh == 0, "visuals must be primitives"
    colliding = {
        m.geom(g).name for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]
    }
    assert colliding == {"left_pad", "right_pad", "hand_capsule", "table_top"}
    assert m.geom_friction[idx.left_pad][0] == robot.FINGER_FRICTION
    assert m.body_pos[m.body("panda_link0").id].tolist() == list(robot.BASE_POS)


def test_rest_pose_tcp_points_down(model):
    d = mujoco.MjData(model)
    d.qpos[:] = robot.REST_QPOS
    mujoco.mj_forward(model, d)
    idx = robot.PandaIndices.from_model(model)
    z_axis = d.site_xmat[idx.tcp_site].reshape(3, 3)[:, 2]
    np.testing.assert_allclose(z_axis, [0, 0, -1], atol=1e-3)
    assert 0.1 < d.site_xpos[idx.tcp_site][2] < 0.25
    # gravcomp: holding the rest targets keeps the arm in place
    d.ctrl[:] = robot.REST_QPOS
    for _ in range(100):
        mujoco.mj_step(model, d)
    np.testing.assert_allclose(d.qpos[:7], robot.REST_QPOS[:7], atol=2e-3)


def test_cache_loads_without_package(tmp_path, monkeypatch):
    monkeypatch.setenv("RZJAX_CACHE_DIR", str(tmp_path))
    xml = mjcf.panda_mjcf()
    assert (tmp_path / "robots" / f"{mjcf.PANDA_KEY}.xml").is_file()

    def missing():
        raise FileNotFoundError("no example-robot-data")

    monkeypatch.setattr(cache, "example_robot_data_dir", missing)
    assert mjcf.panda_mjcf() == xml  # served from the cache, package not needed


def test_cache_key_follows_builder_source(tmp_path):
    path = tmp_path / "builder.py"

    def key(text, *inputs):
        path.write_text(text)
        spec = importlib.util.spec_from_file_location("builder", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return cache.source_key("robot", module, *inputs)

    first = key("SIZE = 1\n")
    assert first.startswith("robot_") and first == key("SIZE = 1\n")
    assert key("SIZE = 22\n") != first  # an edited build can't load the stale entry
    assert key("SIZE = 1\n", 0.5) != key("SIZE = 1\n", 0.25)  # nor changed imported inputs
    assert mjcf.PANDA_KEY.startswith("panda_")


def test_stiff_grip_spec():
    plain = mjcf.new_panda_spec().compile()
    stiff = mjcf.new_panda_spec(stiff_grip=True).compile()
    assert mjcf.contact_pads(False) == ("left_pad", "right_pad")
    assert mjcf.contact_pads(True) == mjcf.CAPSULE_PADS
    for name in mjcf.CAPSULE_PADS:
        g = stiff.geom(name)
        assert g.type[0] == mujoco.mjtGeom.mjGEOM_CAPSULE and g.contype[0] == 0
        with pytest.raises(KeyError):
            plain.geom(name)
    for name in robot.JOINTS:
        dof = stiff.joint(name).dofadr[0]
        assert stiff.dof_armature[dof] == mjcf.STIFF_ARMATURE
        assert plain.dof_armature[plain.joint(name).dofadr[0]] == pytest.approx(0.1)


def test_controller_maps():
    q = jnp.arange(9, dtype=jnp.float32) * 0.1
    a = jnp.array([1, -1, 0, 0.5, 0, 0, 0, -1.0])
    ctrl = robot.joint_delta_ctrl(q, a)
    np.testing.assert_allclose(ctrl[:7], q[:7] + 0.1 * a[:7], atol=1e-6)
    np.testing.assert_allclose(ctrl[7:], [-0.01, -0.01], atol=1e-6)
    np.testing.assert_allclose(
        robot.gripper_ctrl(jnp.array([-1.0, 0.0, 1.0])), [-0.01, 0.015, 0.04]
    )
    clean, bad = robot.sanitize_action(jnp.array([jnp.nan, 2, -3, 0, 0, 0, 0, 0]))
    assert bool(bad) and clean.tolist()[:3] == [0.0, 1.0, -1.0]
    with pytest.raises(ValueError, match="shape"):
        robot.sanitize_action(jnp.zeros(7))
    qs = jax.vmap(robot.rest_qpos)(jax.random.split(jax.random.PRNGKey(0), 2000))
    np.testing.assert_allclose(qs[:, 7:], 0.04)
    np.testing.assert_allclose(qs[:, :7].mean(0), robot.REST_QPOS[:7], atol=3e-3)
    np.testing.assert_allclose(qs[:, :7].std(0), 0.02, rtol=0.1)


def test_ik_step_moves_toward_target(model):
    d = mujoco.MjData(model)
    d.qpos[:] = robot.REST_QPOS
    mujoco.mj_forward(model, d)
    idx = robot.PandaIndices.from_model(model)
    mx = mjx.put_model(model)
    dx = mjx.put_data(model, d)
    tcp = jnp.asarray(d.site_xpos[idx.tcp_site])
    target = tcp + jnp.array([0.03, -0.02, -0.04])
    act = jax.jit(
        lambda dd: robot.ik_action(mx, dd, idx, target, jnp.diag(jnp.array([1.0, -1, -1])), 1.0)
    )(dx)
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, d, jacp, None, idx.tcp_site)
    moved = jacp[:, :7] @ (0.1 * np.asarray(act[:7]))
    err = np.asarray(target - tcp)
    cos = moved @ err / (np.linalg.norm(moved) * np.linalg.norm(err))
    assert cos > 0.9, cos
    assert np.all(np.abs(np.asarray(act)) <= 1.0)


def test_cartesian_action_steps_toward_target(model):
    d = mujoco.MjData(model)
    d.qpos[:] = robot.REST_QPOS
    mujoco.mj_forward(model, d)
    idx = robot.PandaIndices.from_model(model)
    task = SimpleNamespace(idx=idx, mjx_model=mjx.put_model(model))
    tcp = jnp.asarray(d.site_xpos[idx.tcp_site])
    target = tcp + jnp.array([0.03, -0.02, -0.04])

    def both(dd):
        free = cartesian_action(task, dd, target, 0.5, target_mat=down_mat(0.1), max_dp=0.02)
        top = cartesian_action(task, dd, target, 0.5, yaw=0.1, max_dp=0.02, **TOP_DOWN)
        return free, top

    jacp = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, d, jacp, None, idx.tcp_site)
    for act in jax.jit(both)(mjx.put_data(model, d)):
        moved = jacp[:, :7] @ (0.1 * np.asarray(act[:7]))
        err = np.asarray(target - tcp)
        assert moved @ err / (np.linalg.norm(moved) * np.linalg.norm(err)) > 0.9
        assert float(act[7]) == 0.5 and np.all(np.abs(np.asarray(act)) <= 1.0)
    with pytest.raises(ValueError, match="exactly one"):
        cartesian_action(task, mjx.put_data(model, d), target, 0.5)


def test_look_at_conversion():
    xy = np.asarray(scene.look_at_xyaxes((0.6, 0.7, 0.6), (0.0, 0.0, 0.35))).reshape(2, 3)
    np.testing.assert_allclose(np.linalg.norm(xy, axis=1), 1.0)
    assert abs(xy[0] @ xy[1]) < 1e-9 and abs(xy[0][2]) < 1e-9  # right vector is horizontal
    forward = -np.cross(xy[0], xy[1])
    expect = np.array([-0.6, -0.7, -0.25]) / np.linalg.norm([0.6, 0.7, 0.25])
    np.testing.assert_allclose(forward, expect, atol=1e-9)
    with pytest.raises(ValueError, match="parallel"):
        scene.look_at_xyaxes((0, 0, 1), (0, 0, 0))


def test_camera_fovy_in_degrees(model):
    assert model.cam_fovy[model.camera("cam").id] == pytest.approx(math.degrees(1.0))


def test_the_panda_solver_settings_are_written_once_and_reach_the_model():
    """PandaConfig (Newton iterations) and PandaCubeConfig (also line search and friction cone)
    declare the solver fields and their rules once; a task's config only sets its values, keeps
    its field order (the stored episodes' fingerprint reads it) and its model steps with them."""
    import dataclasses

    from rzjax import tasks
    from rzjax.tasks.panda.task import PandaConfig, PandaCubeConfig

    cones = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC,
             "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}
    expected = {  # timestep, Newton, line search, cone (set_solver's defaults where not a field)
        "push_cube": (0.01, 4, 4, "elliptic"), "stack_cube": (0.01, 10, 8, "pyramidal"),
        "peg_insertion": (0.005, 8, 8, "pyramidal"), "open_drawer": (0.005, 4, 8, "pyramidal")}
    for name, (dt, newton, ls, cone) in expected.items():
        config = tasks.default_config(name)
        cls = type(config)
        assert issubclass(cls, PandaCubeConfig if name.endswith("_cube") else PandaConfig)
        assert not vars(cls)["RULES"].keys() & {"solver_iterations", "ls_iterations", "cone"}
        fields = [f.name for f in dataclasses.fields(cls)]
        cube = ["ls_iterations", "cone"] if name.endswith("_cube") else []
        assert fields[6:7 + len(cube)] == ["solver_iterations", *cube], name  # after TaskConfig's
        opt = tasks.make(name).mj_model.opt
        assert (opt.timestep, opt.iterations, opt.ls_iterations, opt.cone) == (
            dt, newton, ls, cones[cone]), name
    with pytest.raises(ValueError, match="StackCubeConfig.cone='soft': must be one of"):
        tasks.make_config("stack_cube", cone="soft")
    with pytest.raises(ValueError, match="OpenDrawerConfig.solver_iterations=0: must be an int"):
        tasks.make_config("open_drawer", solver_iterations=0)
