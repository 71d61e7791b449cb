"""Ray casting over a scene: nearest hit for camera rays, any hit for shadow rays.

The loops over geoms are unrolled in Python (the geom types are static, from `Scene`), each
step keeping a running (t, primitive id), so XLA fuses a whole frame batch into one elementwise
kernel. Per-geom, per-frame constants are computed first on tiny [G, k] arrays.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco

from rzjax.render import intersect as ix

PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)
SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
ELLIPSOID = int(mujoco.mjtGeom.mjGEOM_ELLIPSOID)
BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)

# Triangles: unrolled up to this many, else a lax.scan over chunks of this size.
_TRI_UNROLL = 64
_TRI_CHUNK = 32
SHADOW_EPS = 1e-4


def materialize(fn, runtime_scalar, *args):
    """Evaluate `fn(*args)` as its own kernel(s) whose outputs are written to memory.

    XLA drops `optimization_barrier` before fusion and would otherwise fuse a whole ray cast
    into each of its consumers (e.g. every gather indexed by the hit id) and repeat it there.
    Fusion never crosses a while loop, so `fn` runs in a loop whose single trip XLA cannot
    prove: the bound is `runtime_scalar == runtime_scalar`, a float from the frame's data (NaN
    data renders nothing, no worse than rendering NaN poses). The small float inputs get
    `+ 0.0 * i` (i: the loop counter, not folded for floats) so loop-invariant code motion
    cannot hoist `fn` out of the loop again.
    """
    out_shape = jax.eval_shape(fn, *args)
    init = jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), out_shape)
    trips = (runtime_scalar == runtime_scalar).astype(jnp.int32)

    def tie(x, zero):
        small_float = isinstance(x, jax.Array) and x.dtype == jnp.float32 and x.size <= 4096
        return x + zero if small_float else x

    def body(carry):
        i, _ = carry
        zero = i.astype(jnp.float32) * 0.0
        tied = jax.tree_util.tree_map(lambda x: tie(x, zero), args)
        return i + 1, fn(*tied)

    _, out = jax.lax.while_loop(lambda c: c[0] < trips, body, (jnp.int32(0), init))
    return out


def _cols(a):
    """Split the last axis of `a` into a tuple of arrays."""
    return tuple(a[..., k] for k in range(a.shape[-1]))


def _analytic_count(scene) -> int:
    return sum(count for _, _, count in scene.type_groups)


def _scale_rows(scene, n):
    """1/size for ellipsoids (maps them to the unit sphere), 1 elsewhere: f32[n, 3]."""
    is_ell = (scene.geom_type[:n] == ELLIPSOID)[:, None]
    return jnp.where(is_ell, 1.0 / scene.geom_size[:n], 1.0)


def _hit(typ, o, d, dd, inv_dd, size, t_near):
    if typ == PLANE:
        return ix.plane(o, d, size, t_near)
    if typ == SPHERE:
        return ix.sphere(o, d, dd, inv_dd, size[0], t_near)
    if typ == ELLIPSOID:
        return ix.unit_sphere(o, d, t_near)
    if typ == BOX:
        return ix.box(o, d, size, t_near)
    if typ == CAPSULE:
        return ix.capsule(o, d, dd, inv_dd, size[0], size[1], t_near)
    if typ == CYLINDER:
        return ix.cylinder(o, d, size[0], size[1], t_near)
    raise AssertionError(f"unhandled geom type {typ}")


def _triangle_world(scene, xpos, xmat):
    """World-frame triangle vertex and edges for this frame: three f32[T, 3]."""
    g = scene.tri_geom
    rot = xmat[g]
    v0 = xpos[g] + jnp.einsum("tij,tj->ti", rot, scene.tri_v0)
    e1 = jnp.einsum("tij,tj->ti", rot, scene.tri_e1)
    e2 = jnp.einsum("tij,tj->ti", rot, scene.tri_e2)
    return v0, e1, e2


def _triangle_loop(table, step, carry):
    """Run `step(carry, row, index)` over the rows of a triangle table (unrolled or scanned)."""
    n = table.shape[0]
    if n <= _TRI_UNROLL:
        for k in range(n):
            carry = step(carry, table[k], k)
        return carry
    pad = (-n) % _TRI_CHUNK
    padded = jnp.concatenate([table, jnp.broadcast_to(_pad_row(table), (pad, table.shape[1]))])
    chunks = padded.reshape(-1, _TRI_CHUNK, table.shape[1])

    def body(c, xs):
        rows, base = xs
        for k in range(_TRI_CHUNK):
            c = step(c, rows[k], base + k)
        return c, None

    bases = jnp.arange(chunks.shape[0], dtype=jnp.int32) * _TRI_CHUNK
    carry, _ = jax.lax.scan(body, carry, (chunks, bases))
    return carry


def _pad_row(table):
    # A degenerate triangle far away: never hit (its coefficients give t < 0).
    row = jnp.zeros((table.shape[1],), table.dtype)
    return row.at[-1].set(-1.0)


def id_bits(scene) -> int:
    """Low mantissa bits of the hit key that hold the primitive id (see `cast_primary`)."""
    return max(1, int(_analytic_count(scene) + scene.n_triangles).bit_length())


def decode_key(scene, key):
    """(t, prim) from hit keys: t truncated to 23 - id_bits mantissa bits, prim -1 = no hit."""
    mask = (1 << id_bits(scene)) - 1
    t = jax.lax.bitcast_convert_type(key & ~mask, jnp.float32)
    prim = mask - 1 - (key & mask)
    # The all-ones id (no hit) decodes to -1; ids past the primitives only arise from a key
    # left at its initial 0 (an env whose data is NaN), which counts as background too.
    n = _analytic_count(scene) + scene.n_triangles
    return t, jnp.where((prim < 0) | (prim >= n), -1, prim)


def cast_primary(scene, xpos, xmat, cam_pos, cam_rot, u, v):
    """Nearest-hit keys int32[H, W] of camera rays through slopes u[1, W] / v[H, 1].

    A key is the bit pattern of the (positive) hit distance t with its low mantissa bits
    replaced by (mask - 1 - primitive id), so the running nearest hit is one integer `minimum`
    per primitive and a single output array (one fused kernel); exact ties go to the higher id,
    like OpenGL's later-drawn geom in MuJoCo. Primitive ids index analytic geoms 0..A-1, then
    triangles A..A+T-1; the all-ones low bits (mask) mean no hit before the far clip.
    `xpos`/`xmat` are the visible geoms' poses. Decode with `decode_key`.
    """
    n = _analytic_count(scene)
    bits = id_bits(scene)
    if bits > 16:
        raise ValueError(f"too many primitives ({n + scene.n_triangles}) for the hit key")
    mask = (1 << bits) - 1
    t_near, t_far = scene.clip[0], scene.clip[1]
    # World ray direction d = u*x_cam + v*y_cam - z_cam (shared by all geoms).
    dw = tuple(cam_rot[k, 0] * u + cam_rot[k, 1] * v - cam_rot[k, 2] for k in range(3))
    dd = u * u + v * v + 1.0
    inv_dd = ix.recip(dd)
    shape = jnp.broadcast_shapes(u.shape, v.shape)

    def key_of(t, i):
        return (jax.lax.bitcast_convert_type(t, jnp.int32) & ~mask) | (mask - 1 - i)

    best = jnp.full(shape, key_of(t_far, -1), jnp.int32)

    if n:
        rot_t = jnp.swapaxes(xmat[:n], 1, 2)  # world -> local
        scale = _scale_rows(scene, n)
        m_u = rot_t @ cam_rot[:, 0] * scale
        m_v = rot_t @ cam_rot[:, 1] * scale
        m_1 = -(rot_t @ cam_rot[:, 2]) * scale
        o_loc = jnp.einsum("gij,gj->gi", rot_t, cam_pos - xpos[:n]) * scale
        is_sphere = (scene.geom_type[:n] == SPHERE)[:, None]
        o_loc = jnp.where(is_sphere, cam_pos - xpos[:n], o_loc)  # spheres: world frame
        table = jnp.concatenate([m_u, m_v, m_1, o_loc], axis=1)
        for typ, start, count in scene.type_groups:
            for i in range(start, start + count):
                row = _cols(table[i])
                size = _cols(scene.geom_size[i])
                o = row[9:12]
                if typ == SPHERE:
                    d = dw
                else:
                    d = tuple(row[k] * u + row[3 + k] * v + row[6 + k] for k in range(3))
                t = _hit(typ, o, d, dd, inv_dd, size, t_near)
                best = jnp.minimum(best, key_of(t, i))

    if scene.n_triangles:
        v0, e1, e2 = _triangle_world(scene, xpos, xmat)
        # Every term of Moller-Trumbore with a fixed origin is affine in (u, v): precompute
        # the coefficients per triangle so a pixel costs ~15 flops per triangle.
        s = cam_pos - v0
        q = jnp.cross(s, e1)
        cols = []
        for axis in range(3):
            dk = cam_rot[:, axis] * (-1.0 if axis == 2 else 1.0)
            p = jnp.cross(jnp.broadcast_to(dk, e2.shape), e2)
            cols.append(jnp.stack([(e1 * p).sum(-1), (s * p).sum(-1), q @ dk], axis=1))
        coef = jnp.stack(cols, axis=2).reshape(-1, 9)  # (det, nu, nv) x (u, v, 1)
        table = jnp.concatenate([coef, (e2 * q).sum(-1, keepdims=True)], axis=1)

        def step(best, row, k):
            det = row[0] * u + row[1] * v + row[2]
            inv = ix.recip(det)
            bu = (row[3] * u + row[4] * v + row[5]) * inv
            bv = (row[6] * u + row[7] * v + row[8]) * inv
            t = row[9] * inv
            hit = (bu >= 0) & (bv >= 0) & (bu + bv <= 1) & (t > t_near)
            return jnp.minimum(best, key_of(jnp.where(hit, t, ix.INF), n + k))

        best = _triangle_loop(table, step, best)
    return best


def cast_shadow(scene, xpos, xmat, origin, direction, t_max, directional: bool):
    """True where the segment origin + t*direction, SHADOW_EPS < t < t_max, hits any geom.

    origin: world point tuple of [H, W] arrays. direction: tuple of scalars when
    `directional`, else of [H, W] arrays.
    """
    n = _analytic_count(scene)
    shape = origin[0].shape
    blocked = jnp.zeros(shape, bool)
    dd = ix.dot(direction, direction)
    inv_dd = ix.recip(dd)
    if n:
        rot_t = jnp.swapaxes(xmat[:n], 1, 2) * _scale_rows(scene, n)[:, :, None]
        center = jnp.einsum("gij,gj->gi", rot_t, xpos[:n])
        parts = [rot_t.reshape(n, 9), center]
        if directional:
            parts.append(rot_t @ jnp.stack(direction))
        table = jnp.concatenate(parts, axis=1)
        for typ, start, count in scene.type_groups:
            for i in range(start, start + count):
                row = _cols(table[i])
                size = _cols(scene.geom_size[i])
                if typ == SPHERE:
                    o = tuple(origin[k] - xpos[i, k] for k in range(3))
                    d = direction
                else:
                    o = tuple(ix.dot(row[3 * k : 3 * k + 3], origin) - row[9 + k] for k in range(3))
                    if directional:
                        d = row[12:15]
                    else:
                        d = tuple(ix.dot(row[3 * k : 3 * k + 3], direction) for k in range(3))
                t = _hit(typ, o, d, dd, inv_dd, size, SHADOW_EPS)
                blocked = blocked | (t < t_max)

    if scene.n_triangles:
        v0, e1, e2 = _triangle_world(scene, xpos, xmat)
        table = jnp.concatenate([v0, e1, e2], axis=1)

        def step(carry, row, k):
            del k
            t = ix.triangle(origin, direction, row[0:3], row[3:6], row[6:9], SHADOW_EPS)
            return carry | (t < t_max)

        # Padded rows are all-zero triangles: det = 0 gives NaN, which never counts as a hit.
        blocked = _triangle_loop(table, step, blocked)
    return blocked
