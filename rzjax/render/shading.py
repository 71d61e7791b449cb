"""Surface normals, texture look-ups and Lambert + ambient + Blinn-Phong shading of hits.

Everything per pixel is written component-wise on [H, W] arrays (vectors are 3-tuples) and
per-geom parameters are fetched with 1-D gathers by the hit geom, so XLA can fuse shading into
a few elementwise kernels instead of materialising [H, W, 3, 3] tensors for matrix products.
"""

from __future__ import annotations

import functools

import jax.numpy as jnp
import mujoco

from rzjax.render import raycast
from rzjax.render.intersect import dot

_DIRECTIONAL = int(mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
_SPOT = int(mujoco.mjtLightType.mjLIGHT_SPOT)
_SHADOW_OFFSET = 2e-4  # metres along the normal, so shadow rays do not re-hit their surface


def _scale(a, s):
    return tuple(x * s for x in a)


def _unit(a):
    inv = jnp.reciprocal(jnp.sqrt(jnp.maximum(dot(a, a), 1e-24)))
    return _scale(a, inv)


def hit_geom(scene, prim):
    """Visible-geom index of each pixel's primitive (0 where nothing was hit)."""
    n = raycast._analytic_count(scene)
    if scene.n_triangles:
        tri = scene.tri_geom[jnp.clip(prim - n, 0, scene.n_triangles - 1)]
        g = jnp.where(prim >= n, tri, prim)
    else:
        g = prim
    return jnp.maximum(g, 0)


def _local_normal(scene, typ, size, q, prim):
    """Outward normal (not normalised) in the geom frame at local hit point q."""
    qx, qy, qz = q
    sx, sy, sz = size
    zero, one = jnp.zeros_like(qx), jnp.ones_like(qx)
    tiny = 1e-12
    # Box: the face whose slab the point is closest to leaving.
    rx = jnp.abs(qx) / jnp.maximum(sx, tiny)
    ry = jnp.abs(qy) / jnp.maximum(sy, tiny)
    rz = jnp.abs(qz) / jnp.maximum(sz, tiny)
    bx = (rx >= ry) & (rx >= rz)
    by = ~bx & (ry >= rz)
    bz = ~bx & ~by
    box = (jnp.where(bx, jnp.sign(qx), 0.0), jnp.where(by, jnp.sign(qy), 0.0),
           jnp.where(bz, jnp.sign(qz), 0.0))  # fmt: skip
    ellipsoid = (qx / jnp.maximum(sx * sx, tiny), qy / jnp.maximum(sy * sy, tiny),
                 qz / jnp.maximum(sz * sz, tiny))  # fmt: skip
    capsule = (qx, qy, qz - jnp.clip(qz, -sy, sy))
    rho = jnp.sqrt(qx * qx + qy * qy)
    on_cap = jnp.abs(qz) / jnp.maximum(sy, tiny) >= rho / jnp.maximum(sx, tiny)
    cylinder = (jnp.where(on_cap, 0.0, qx), jnp.where(on_cap, 0.0, qy),
                jnp.where(on_cap, jnp.sign(qz), 0.0))  # fmt: skip
    normal = (zero, zero, one)  # plane
    for kind, value in (
        (raycast.SPHERE, q),
        (raycast.ELLIPSOID, ellipsoid),
        (raycast.BOX, box),
        (raycast.CAPSULE, capsule),
        (raycast.CYLINDER, cylinder),
    ):
        if any(t == kind for t, _, _ in scene.type_groups):
            normal = tuple(jnp.where(typ == kind, a, b) for a, b in zip(value, normal, strict=True))
    if scene.n_triangles:
        n = raycast._analytic_count(scene)
        k = jnp.clip(prim - n, 0, scene.n_triangles - 1)
        is_tri = prim >= n
        normal = tuple(jnp.where(is_tri, scene.tri_normal[:, c][k], normal[c]) for c in range(3))
    return normal


def _texture(scene, options, g, typ, q):
    """Texture colour (RGB tuple in [0, 1]) at local plane point q; 1 where untextured."""
    colour = (1.0, 1.0, 1.0)
    slot = scene.geom_tex[g]
    if options.textures and scene.tex_data.shape[0] > 3:
        s = jnp.maximum(slot, 0)
        adr, w, h = (scene.tex_info[:, k][s] for k in range(3))
        su = q[0] * scene.geom_texrepeat[:, 0][g]
        sv = q[1] * scene.geom_texrepeat[:, 1][g]
        su, sv = su - jnp.floor(su), sv - jnp.floor(sv)
        col = jnp.clip((su * w).astype(jnp.int32), 0, w - 1)
        row = jnp.clip(((1.0 - sv) * h).astype(jnp.int32), 0, h - 1)
        base = adr + (row * w + col) * 3
        textured = slot >= 0
        colour = tuple(
            jnp.where(textured, scene.tex_data[base + c].astype(jnp.float32) / 255.0, 1.0)
            for c in range(3)
        )
    if options.checker_floor:
        size = options.checker_size
        cells = jnp.floor(q[0] / size) + jnp.floor(q[1] / size)
        dark = (jnp.mod(cells, 2.0) == 1.0) & (typ == raycast.PLANE) & (slot < 0)
        colour = tuple(jnp.where(dark, 0.6 * c, c) for c in colour)
    return colour


def light_world(scene, body_xpos, body_xmat):
    """World position and unit direction of every active light: two f32[L, 3]."""
    b = scene.light_bodyid
    rot = body_xmat[b].reshape(-1, 3, 3)
    pos = body_xpos[b] + jnp.einsum("lij,lj->li", rot, scene.light_pos)
    direction = jnp.einsum("lij,lj->li", rot, scene.light_dir)
    direction = direction / jnp.maximum(jnp.linalg.norm(direction, axis=-1, keepdims=True), 1e-12)
    return pos, direction


def shade(scene, options, xpos, xmat, lights, cam_pos, cam_rot, u, v, t, prim):
    """RGB in [0, 1], f32[H, W, 3], of the nearest hits (t, prim) of the rays (u, v)."""
    d = tuple(cam_rot[k, 0] * u + cam_rot[k, 1] * v - cam_rot[k, 2] for k in range(3))
    hit = prim >= 0
    g = hit_geom(scene, prim)
    typ = scene.geom_type[g]
    point = tuple(cam_pos[k] + t * d[k] for k in range(3))
    rot = [[xmat[:, i, j][g] for j in range(3)] for i in range(3)]  # rot[i][j]: [H, W]
    rel = tuple(point[k] - xpos[:, k][g] for k in range(3))
    q = tuple(sum(rot[i][j] * rel[i] for i in range(3)) for j in range(3))  # geom frame
    size = tuple(scene.geom_size[:, k][g] for k in range(3))
    n_loc = _local_normal(scene, typ, size, q, prim)
    normal = _unit(tuple(sum(rot[i][j] * n_loc[j] for j in range(3)) for i in range(3)))
    view = _unit(_scale(d, -1.0))
    # Face the viewer (two-sided meshes, rays grazing a face from inside a box seam).
    flip = jnp.where(dot(normal, view) < 0, -1.0, 1.0)
    normal = _scale(normal, flip)

    tex = _texture(scene, options, g, typ, q)
    base = tuple(scene.geom_rgba[:, c][g] * tex[c] for c in range(3))
    spec_mat, shininess, emission = (scene.geom_material[:, k][g] for k in range(3))
    exponent = jnp.maximum(128.0 * shininess, 1.0)
    colour = [b * (options.ambient + emission) for b in base]

    def add_light(to_light, ambient, diffuse, specular, gain):
        ndl = jnp.maximum(dot(normal, to_light), 0.0)
        half = _unit(tuple(a + b for a, b in zip(to_light, view, strict=True)))
        ndh = jnp.maximum(dot(normal, half), 1e-6)
        spec = jnp.where(ndl > 0, jnp.exp(exponent * jnp.log(ndh)), 0.0)
        spec = options.specular * spec_mat * spec * gain
        for c in range(3):
            colour[c] = (
                colour[c] + ambient[c] * base[c] + gain * diffuse[c] * base[c] * ndl
                + specular[c] * spec
            )  # fmt: skip

    light_pos, light_dir = lights
    for k, kind in enumerate(scene.light_types):
        directional = kind == _DIRECTIONAL
        gain = 1.0
        if directional:
            to_light = tuple(-light_dir[k, c] for c in range(3))
        else:
            vec = tuple(light_pos[k, c] - point[c] for c in range(3))
            dist = jnp.sqrt(jnp.maximum(dot(vec, vec), 1e-12))
            to_light = _scale(vec, 1.0 / dist)
            att = scene.light_attenuation[k]
            gain = 1.0 / jnp.maximum(att[0] + att[1] * dist + att[2] * dist * dist, 1e-6)
            if kind == _SPOT:
                cos_a = -dot(to_light, tuple(light_dir[k, c] for c in range(3)))
                cone = jnp.exp(scene.light_exponent[k] * jnp.log(jnp.maximum(cos_a, 1e-6)))
                gain = gain * jnp.where(cos_a >= scene.light_cutoff[k], cone, 0.0)
        if options.shadows and k == scene.shadow_light:
            # The offset grows with t: the hit key keeps t to ~2^-(23 - id bits) relative.
            offset = _SHADOW_OFFSET + 2e-4 * t
            origin = tuple(point[c] + offset * normal[c] for c in range(3))
            if directional:
                cast = functools.partial(raycast.cast_shadow, t_max=jnp.inf, directional=True)
                blocked = raycast.materialize(cast, t[0, 0], scene, xpos, xmat, origin, to_light)
            else:
                seg = tuple(light_pos[k, c] - origin[c] for c in range(3))
                cast = functools.partial(raycast.cast_shadow, t_max=1.0, directional=False)
                blocked = raycast.materialize(cast, t[0, 0], scene, xpos, xmat, origin, seg)
            gain = jnp.where(blocked, 0.0, gain)
        add_light(
            to_light,
            scene.light_ambient[k],
            scene.light_diffuse[k],
            scene.light_specular[k],
            gain,
        )
    if options.headlight == "on" or (options.headlight == "auto" and not scene.light_types):
        hl = scene.headlight
        add_light(tuple(cam_rot[c, 2] for c in range(3)), hl[0], hl[1], hl[2], 1.0)

    background = options.background
    rgb = [jnp.where(hit, jnp.clip(colour[c], 0.0, 1.0), background[c]) for c in range(3)]
    return jnp.stack(rgb, axis=-1)
