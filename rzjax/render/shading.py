"""Surface normals, texture look-ups and Lambert + ambient + Blinn-Phong shading of hits."""

from __future__ import annotations

import functools

import jax.numpy as jnp
import mujoco

from rzjax.render import raycast

_DIRECTIONAL = int(mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
_SPOT = int(mujoco.mjtLightType.mjLIGHT_SPOT)
_SHADOW_OFFSET = 2e-4  # metres along the normal, so shadow rays do not re-hit their surface


def _normalize(x):
    return x * jnp.reciprocal(jnp.sqrt(jnp.maximum((x * x).sum(-1, keepdims=True), 1e-24)))


def hit_geom(scene, prim):
    """Visible-geom index of each pixel's primitive (0 where nothing was hit)."""
    n = raycast._analytic_count(scene)
    if scene.n_triangles:
        tri = scene.tri_geom[jnp.clip(prim - n, 0, scene.n_triangles - 1)]
        g = jnp.where(prim >= n, tri, prim)
    else:
        g = prim
    return jnp.maximum(g, 0)


def _local_normal(scene, geom_type, size, q, prim):
    """Outward normal in the geom frame at local hit point q[..., 3] (not normalised)."""
    qx, qy, qz = q[..., 0], q[..., 1], q[..., 2]
    sx, sy, sz = size[..., 0], size[..., 1], size[..., 2]
    zeros, ones = jnp.zeros_like(qx), jnp.ones_like(qx)
    sphere = q
    ellipsoid = q / jnp.maximum(size * size, 1e-12)
    # Box: the face whose slab the point is closest to leaving.
    r = jnp.abs(q) / jnp.maximum(size, 1e-12)
    axis = jnp.argmax(r, axis=-1)
    box = jnp.where(jnp.arange(3) == axis[..., None], jnp.sign(q), 0.0)
    capsule = jnp.stack([qx, qy, qz - jnp.clip(qz, -sy, sy)], -1)
    rho = jnp.sqrt(qx * qx + qy * qy)
    on_cap = jnp.abs(qz) / jnp.maximum(sy, 1e-12) >= rho / jnp.maximum(sx, 1e-12)
    cap = jnp.stack([zeros, zeros, jnp.sign(qz)], -1)
    cylinder = jnp.where(on_cap[..., None], cap, jnp.stack([qx, qy, zeros], -1))
    plane = jnp.stack([zeros, zeros, ones], -1)
    del sz
    t = geom_type[..., None]
    normal = jnp.where(t == raycast.SPHERE, sphere, plane)
    normal = jnp.where(t == raycast.ELLIPSOID, ellipsoid, normal)
    normal = jnp.where(t == raycast.BOX, box, normal)
    normal = jnp.where(t == raycast.CAPSULE, capsule, normal)
    normal = jnp.where(t == raycast.CYLINDER, cylinder, normal)
    if scene.n_triangles:
        n = raycast._analytic_count(scene)
        tri_n = scene.tri_normal[jnp.clip(prim - n, 0, scene.n_triangles - 1)]
        normal = jnp.where((prim >= n)[..., None], tri_n, normal)
    return normal


def _texture(scene, options, g, q):
    """Texture colour (RGB in [0, 1]) at local plane point q; 1 where untextured."""
    slot = scene.geom_tex[g]
    colour = jnp.ones(q.shape[:-1] + (3,), jnp.float32)
    if options.textures and scene.tex_data.shape[0] > 3:
        info = scene.tex_info[jnp.maximum(slot, 0)]
        adr, w, h = info[..., 0], info[..., 1], info[..., 2]
        st = q[..., :2] * scene.geom_texrepeat[g]
        st = st - jnp.floor(st)
        col = jnp.clip((st[..., 0] * w).astype(jnp.int32), 0, w - 1)
        row = jnp.clip(((1.0 - st[..., 1]) * h).astype(jnp.int32), 0, h - 1)
        base = adr + (row * w + col) * 3
        texel = jnp.stack([scene.tex_data[base + c] for c in range(3)], -1)
        colour = jnp.where((slot >= 0)[..., None], texel.astype(jnp.float32) / 255.0, colour)
    if options.checker_floor:
        cells = jnp.floor(q[..., 0] / options.checker_size) + jnp.floor(
            q[..., 1] / options.checker_size
        )
        dark = jnp.mod(cells, 2.0) == 1.0
        plane_plain = (scene.geom_type[g] == raycast.PLANE) & (slot < 0)
        colour = jnp.where((plane_plain & dark)[..., None], colour * 0.6, colour)
    return colour


def light_world(scene, body_xpos, body_xmat):
    """World position and unit direction of every active light: two f32[L, 3]."""
    b = scene.light_bodyid
    rot = body_xmat[b].reshape(-1, 3, 3)
    pos = body_xpos[b] + jnp.einsum("lij,lj->li", rot, scene.light_pos)
    direction = _normalize(jnp.einsum("lij,lj->li", rot, scene.light_dir))
    return pos, direction


def shade(scene, options, xpos, xmat, lights, cam_pos, cam_rot, u, v, t, prim):
    """RGB in [0, 1], f32[H, W, 3], of the nearest hits (t, prim) of the rays (u, v)."""
    dw = jnp.stack(
        [cam_rot[k, 0] * u + cam_rot[k, 1] * v - cam_rot[k, 2] for k in range(3)], -1
    )  # [H, W, 3]
    hit = prim >= 0
    g = hit_geom(scene, prim)
    point = cam_pos + t[..., None] * dw
    rot = xmat[g]  # [H, W, 3, 3]
    q = jnp.einsum("...ji,...j->...i", rot, point - xpos[g])  # world -> geom frame
    n_local = _local_normal(scene, scene.geom_type[g], scene.geom_size[g], q, prim)
    normal = _normalize(jnp.einsum("...ij,...j->...i", rot, n_local))
    view = -_normalize(dw)
    # Face the viewer (two-sided meshes, rays grazing a face from inside a box seam).
    normal = jnp.where(((normal * view).sum(-1) < 0)[..., None], -normal, normal)

    rgba = scene.geom_rgba[g]
    base = rgba[..., :3] * _texture(scene, options, g, q)
    mat = scene.geom_material[g]
    spec_mat, shininess, emission = mat[..., 0:1], mat[..., 1:2], mat[..., 2:3]
    exponent = jnp.maximum(128.0 * shininess, 1.0)
    colour = base * (options.ambient + emission)

    def add_light(colour, to_light, ambient, diffuse, specular, gain):
        ndl = jnp.maximum((normal * to_light).sum(-1, keepdims=True), 0.0)
        half = _normalize(to_light + view)
        ndh = jnp.maximum((normal * half).sum(-1, keepdims=True), 1e-6)
        spec = jnp.where(ndl > 0, jnp.exp(exponent * jnp.log(ndh)), 0.0)
        lit = diffuse * base * ndl + options.specular * spec_mat * specular * spec
        return colour + ambient * base + gain * lit

    light_pos, light_dir = lights
    for k, kind in enumerate(scene.light_types):
        directional = kind == _DIRECTIONAL
        if directional:
            to_light = jnp.broadcast_to(-light_dir[k], point.shape)
            gain = jnp.ones(point.shape[:-1] + (1,), jnp.float32)
        else:
            vec = light_pos[k] - point
            dist = jnp.sqrt(jnp.maximum((vec * vec).sum(-1, keepdims=True), 1e-12))
            to_light = vec / dist
            att = scene.light_attenuation[k]
            gain = 1.0 / jnp.maximum(att[0] + att[1] * dist + att[2] * dist * dist, 1e-6)
            if kind == _SPOT:
                cos_a = -(to_light * light_dir[k]).sum(-1, keepdims=True)
                cone = jnp.exp(scene.light_exponent[k] * jnp.log(jnp.maximum(cos_a, 1e-6)))
                gain = gain * jnp.where(cos_a >= scene.light_cutoff[k], cone, 0.0)
        if options.shadows and k == scene.shadow_light:
            # The offset grows with t: the hit key keeps t to ~2^-(23 - id bits) relative.
            origin = point + (_SHADOW_OFFSET + 2e-4 * t[..., None]) * normal
            o = tuple(origin[..., i] for i in range(3))
            if directional:
                d = tuple(-light_dir[k, i] for i in range(3))
                cast = functools.partial(raycast.cast_shadow, t_max=jnp.inf, directional=True)
                blocked = raycast.materialize(cast, t[0, 0], scene, xpos, xmat, o, d)
            else:
                vec = light_pos[k] - origin
                d = tuple(vec[..., i] for i in range(3))
                cast = functools.partial(raycast.cast_shadow, t_max=1.0, directional=False)
                blocked = raycast.materialize(cast, t[0, 0], scene, xpos, xmat, o, d)
            gain = jnp.where(blocked[..., None], 0.0, gain)
        colour = add_light(
            colour,
            to_light,
            scene.light_ambient[k],
            scene.light_diffuse[k],
            scene.light_specular[k],
            gain,
        )
    if options.headlight == "on" or (options.headlight == "auto" and not scene.light_types):
        to_cam = jnp.broadcast_to(cam_rot[:, 2], point.shape)
        hl = scene.headlight
        colour = add_light(colour, to_cam, hl[0], hl[1], hl[2], 1.0)

    background = jnp.asarray(options.background, jnp.float32)
    return jnp.where(hit[..., None], jnp.clip(colour, 0.0, 1.0), background)
