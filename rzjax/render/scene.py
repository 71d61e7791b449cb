"""`build_scene`: pack the static, visible geometry of an `mjModel` into a JAX pytree (host)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from rzjax.render.options import RenderOptions

# Analytic geom types in the order the ray caster visits them (cheapest first).
ANALYTIC_TYPES = (
    int(mujoco.mjtGeom.mjGEOM_PLANE),
    int(mujoco.mjtGeom.mjGEOM_SPHERE),
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID),
    int(mujoco.mjtGeom.mjGEOM_BOX),
    int(mujoco.mjtGeom.mjGEOM_CAPSULE),
    int(mujoco.mjtGeom.mjGEOM_CYLINDER),
)
MESH = int(mujoco.mjtGeom.mjGEOM_MESH)
_DEFAULT_RGBA = np.array([0.5, 0.5, 0.5, 1.0], np.float32)
# MuJoCo's default material (used by geoms without one): specular 0.5, shininess 0.5.
_DEFAULT_SPECULAR, _DEFAULT_SHININESS = 0.5, 0.5
_ROLE_RGB = int(mujoco.mjtTextureRole.mjTEXROLE_RGB)
_ROLE_RGBA = int(mujoco.mjtTextureRole.mjTEXROLE_RGBA)
_LIGHT_DIRECTIONAL = int(mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
_LIGHT_SPOT = int(mujoco.mjtLightType.mjLIGHT_SPOT)


def _static(**kw):
    return dataclasses.field(metadata={"static": True}, **kw)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Scene:
    """Static render geometry of one model. Arrays are pytree leaves; layout fields are static.

    Visible geoms are re-indexed 0..G-1: analytic geoms grouped by type (see `type_groups`),
    then mesh geoms. `geom_ids` maps back to model geom ids (what segmentation returns).
    """

    geom_ids: jax.Array  # int32[G] model geom id of each visible geom
    geom_type: jax.Array  # int32[G]
    geom_size: jax.Array  # f32[G, 3] (planes: half extents, inf when MuJoCo's size is 0)
    geom_rgba: jax.Array  # f32[G, 4] after MuJoCo's material rule
    geom_material: jax.Array  # f32[G, 3] specular, shininess, emission
    geom_tex: jax.Array  # int32[G] texture slot (-1: none)
    geom_texrepeat: jax.Array  # f32[G, 2] texture repeats per metre (uniform) or per plane
    tex_data: jax.Array  # uint8[N] all used 2-D textures, RGB, concatenated
    tex_info: jax.Array  # int32[nT, 3] (address, width, height)
    tri_v0: jax.Array  # f32[T, 3] triangle vertex 0, in its geom's frame
    tri_e1: jax.Array  # f32[T, 3] edge v1 - v0
    tri_e2: jax.Array  # f32[T, 3] edge v2 - v0
    tri_normal: jax.Array  # f32[T, 3] unit face normal, geom frame
    tri_geom: jax.Array  # int32[T] visible-geom index of each triangle
    light_ids: jax.Array  # int32[L] model ids of the active lights
    light_bodyid: jax.Array  # int32[L]
    light_pos: jax.Array  # f32[L, 3] in the body frame
    light_dir: jax.Array  # f32[L, 3] in the body frame
    light_ambient: jax.Array  # f32[L, 3]
    light_diffuse: jax.Array  # f32[L, 3]
    light_specular: jax.Array  # f32[L, 3]
    light_attenuation: jax.Array  # f32[L, 3]
    light_cutoff: jax.Array  # f32[L] cos(cutoff)
    light_exponent: jax.Array  # f32[L]
    headlight: jax.Array  # f32[3, 3] ambient, diffuse, specular
    cam_fovy: jax.Array  # f32[ncam] degrees
    clip: jax.Array  # f32[2] znear, zfar in metres (MuJoCo's map.znear/zfar * extent)
    type_groups: tuple[tuple[int, int, int], ...] = _static()  # (type, start, count)
    light_types: tuple[int, ...] = _static()  # mjtLightType of each active light
    shadow_light: int = _static()  # first shadow-casting light (index into the lights) or -1
    camera_names: tuple[str, ...] = _static()
    n_triangles: int = _static()
    ngeom_model: int = _static()

    @property
    def n_geoms(self) -> int:
        """Number of visible geoms."""
        return int(self.geom_ids.shape[0])


def _visible_geoms(m: mujoco.MjModel, options: RenderOptions) -> list[int]:
    supported = set(ANALYTIC_TYPES) | {MESH}
    visible = []
    for g in range(m.ngeom):
        if m.geom_group[g] not in options.geom_groups or m.geom_rgba[g, 3] == 0.0:
            continue
        if int(m.geom_type[g]) not in supported:
            if options.unsupported == "error":
                name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"#{g}"
                type_name = mujoco.mjtGeom(int(m.geom_type[g])).name
                raise NotImplementedError(
                    f"geom {name!r} has type {type_name}, which the renderer cannot draw; "
                    "hide it (geom group 3+) or pass RenderOptions(unsupported='skip')"
                )
            continue
        visible.append(g)
    # Stable sort by ray-casting order; meshes last.
    order = {t: i for i, t in enumerate((*ANALYTIC_TYPES, MESH))}
    return sorted(visible, key=lambda g: order[int(m.geom_type[g])])


def _geom_rgba(m: mujoco.MjModel, g: int) -> np.ndarray:
    rgba = m.geom_rgba[g].astype(np.float32)
    mat = m.geom_matid[g]
    # MuJoCo's rule: a material colours the geom unless the geom's rgba was set explicitly.
    if mat >= 0 and np.allclose(rgba, _DEFAULT_RGBA):
        rgba = m.mat_rgba[mat].astype(np.float32)
    return rgba


def _texture_slot(m: mujoco.MjModel, g: int, options: RenderOptions) -> int:
    """Model texture id used on plane `g` (2-D RGB textures only), or -1."""
    mat = m.geom_matid[g]
    if not options.textures or mat < 0 or m.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE:
        return -1
    for role in (_ROLE_RGB, _ROLE_RGBA):
        tex = int(m.mat_texid[mat, role])
        if tex >= 0 and m.tex_type[tex] == mujoco.mjtTexture.mjTEXTURE_2D:
            return tex
    return -1


def _mesh_triangles(m: mujoco.MjModel, geoms: list[int], budget: int):
    counts = {g: int(m.mesh_facenum[m.geom_dataid[g]]) for g in geoms}
    total = sum(counts.values())
    if total > budget:
        worst = sorted(counts.items(), key=lambda kv: -kv[1])[:5]
        named = ", ".join(
            f"{mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_MESH, m.geom_dataid[g])}: {n}"
            for g, n in worst
        )
        raise ValueError(
            f"scene has {total} visible mesh triangles, over the renderer's budget of {budget} "
            f"(RenderOptions.max_triangles; largest meshes: {named}). Decimate the meshes, "
            "replace them by primitives or convex hulls, hide them (geom group 3+), or raise "
            "the budget (cost grows linearly, see docs/render.md)."
        )
    v0, e1, e2, geom_of = [], [], [], []
    for g in geoms:
        mesh = m.geom_dataid[g]
        vert = m.mesh_vert[m.mesh_vertadr[mesh] : m.mesh_vertadr[mesh] + m.mesh_vertnum[mesh]]
        face = m.mesh_face[m.mesh_faceadr[mesh] : m.mesh_faceadr[mesh] + m.mesh_facenum[mesh]]
        tri = vert[face]  # [F, 3 vertices, 3]
        v0.append(tri[:, 0])
        e1.append(tri[:, 1] - tri[:, 0])
        e2.append(tri[:, 2] - tri[:, 0])
        geom_of.append(np.full(len(face), g))
    if not v0:
        z = np.zeros((0, 3), np.float32)
        return z, z, z, z, np.zeros((0,), np.int64)
    v0, e1, e2 = (np.concatenate(a).astype(np.float32) for a in (v0, e1, e2))
    normal = np.cross(e1, e2)
    normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
    return v0, e1, e2, normal.astype(np.float32), np.concatenate(geom_of)


def _lights(m: mujoco.MjModel):
    active = [i for i in range(m.nlight) if m.light_active[i]]
    types = tuple(int(m.light_type[i]) for i in active)
    if any(
        t not in (_LIGHT_DIRECTIONAL, _LIGHT_SPOT, int(mujoco.mjtLightType.mjLIGHT_POINT))
        for t in types
    ):
        raise NotImplementedError("image lights are not supported by the renderer")
    casting = [k for k, i in enumerate(active) if m.light_castshadow[i]]
    shadow = casting[0] if casting else -1
    cutoff = np.where(
        np.array(types, np.int64) == _LIGHT_SPOT,
        np.cos(np.deg2rad(np.minimum(m.light_cutoff[active], 90.0))) if active else 0.0,
        -1.0,  # no cone for directional and point lights
    )

    def f32(a, shape):
        return np.asarray(a, np.float32).reshape(shape)

    n = len(active)
    arrays = dict(
        light_ids=np.asarray(active, np.int32).reshape(n),
        light_bodyid=np.asarray(m.light_bodyid[active], np.int32).reshape(n),
        light_pos=f32(m.light_pos[active], (n, 3)),
        light_dir=f32(m.light_dir[active], (n, 3)),
        light_ambient=f32(m.light_ambient[active], (n, 3)),
        light_diffuse=f32(m.light_diffuse[active], (n, 3)),
        light_specular=f32(m.light_specular[active], (n, 3)),
        light_attenuation=f32(m.light_attenuation[active], (n, 3)),
        light_cutoff=f32(cutoff, (n,)),
        light_exponent=f32(m.light_exponent[active], (n,)),
    )
    return arrays, types, shadow


def build_scene(mj_model: mujoco.MjModel, options: RenderOptions = RenderOptions()) -> Scene:
    """Select the visible geoms of `mj_model` and pack everything the renderer needs (host)."""
    if not isinstance(mj_model, mujoco.MjModel):
        raise TypeError(f"build_scene expects a mujoco.MjModel, got {type(mj_model).__name__}")
    m = mj_model
    geoms = _visible_geoms(m, options)
    analytic = [g for g in geoms if int(m.geom_type[g]) != MESH]
    meshes = [g for g in geoms if int(m.geom_type[g]) == MESH]
    groups, start = [], 0
    for t in ANALYTIC_TYPES:
        count = sum(1 for g in analytic if int(m.geom_type[g]) == t)
        if count:
            groups.append((t, start, count))
        start += count

    size = m.geom_size[geoms].astype(np.float32).reshape(len(geoms), 3)
    for i, g in enumerate(geoms):
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            # MuJoCo: a plane half-size of 0 means infinite in that direction.
            size[i, :2] = np.where(size[i, :2] > 0, size[i, :2], np.inf)

    tex_ids = [_texture_slot(m, g, options) for g in geoms]
    used = sorted({t for t in tex_ids if t >= 0})
    slot = {t: k for k, t in enumerate(used)}
    tex_chunks, tex_info, adr = [], [], 0
    for t in used:
        w, h, nch = int(m.tex_width[t]), int(m.tex_height[t]), int(m.tex_nchannel[t])
        px = m.tex_data[m.tex_adr[t] : m.tex_adr[t] + w * h * nch].reshape(h * w, nch)
        rgb = px[:, :3] if nch >= 3 else np.repeat(px[:, :1], 3, axis=1)
        tex_chunks.append(rgb.reshape(-1).astype(np.uint8))
        tex_info.append((adr, w, h))
        adr += w * h * 3
    texrepeat = np.zeros((len(geoms), 2), np.float32)
    for i, g in enumerate(geoms):
        if tex_ids[i] >= 0:
            mat = m.geom_matid[g]
            rep = m.mat_texrepeat[mat].astype(np.float32)
            # Non-uniform: repeats across the whole plane -> convert to repeats per metre.
            # MuJoCo maps one texture copy onto 2 m (uniform) or onto the whole plane.
            texrepeat[i] = 0.5 * rep if m.mat_texuniform[mat] else rep / (2.0 * size[i, :2])

    material = np.zeros((len(geoms), 3), np.float32)
    for i, g in enumerate(geoms):
        mat = m.geom_matid[g]
        if mat >= 0:
            material[i] = (m.mat_specular[mat], m.mat_shininess[mat], m.mat_emission[mat])
        else:
            material[i] = (_DEFAULT_SPECULAR, _DEFAULT_SHININESS, 0.0)

    v0, e1, e2, normal, tri_geom_model = _mesh_triangles(m, meshes, options.max_triangles)
    index_of = {g: i for i, g in enumerate(geoms)}
    tri_geom = np.array([index_of[g] for g in tri_geom_model], np.int32)

    lights, light_types, shadow = _lights(m)
    hl = m.vis.headlight
    headlight = np.array([hl.ambient, hl.diffuse, hl.specular], np.float32)

    names = tuple(
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_CAMERA, c) or f"camera{c}" for c in range(m.ncam)
    )
    extent = float(m.stat.extent)
    clip = np.array([m.vis.map.znear * extent, m.vis.map.zfar * extent], np.float32)
    i32 = lambda a: np.asarray(a, np.int32)
    scene = Scene(
        geom_ids=i32(geoms).reshape(len(geoms)),
        geom_type=i32(m.geom_type[geoms]).reshape(len(geoms)),
        geom_size=size,
        geom_rgba=np.array([_geom_rgba(m, g) for g in geoms], np.float32).reshape(-1, 4),
        geom_material=material,
        geom_tex=i32([slot.get(t, -1) for t in tex_ids]).reshape(len(geoms)),
        geom_texrepeat=texrepeat,
        tex_data=np.concatenate(tex_chunks) if tex_chunks else np.zeros((3,), np.uint8),
        tex_info=i32(tex_info).reshape(-1, 3) if tex_info else np.zeros((1, 3), np.int32),
        tri_v0=v0,
        tri_e1=e1,
        tri_e2=e2,
        tri_normal=normal,
        tri_geom=tri_geom,
        headlight=headlight,
        cam_fovy=np.asarray(m.cam_fovy, np.float32).reshape(m.ncam),
        clip=clip,
        type_groups=tuple(groups),
        light_types=light_types,
        shadow_light=shadow,
        camera_names=names,
        n_triangles=int(v0.shape[0]),
        ngeom_model=int(m.ngeom),
        **lights,
    )
    # Device arrays once, so jitted calls do not re-upload the scene every frame.
    return jax.tree_util.tree_map(jnp.asarray, scene)
