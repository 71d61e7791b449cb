"""Analytic ray-primitive intersections in a geom's local frame, written component-wise.

Vectors are tuples of three arrays (x, y, z) that broadcast against each other, so the ray
caster stays a chain of elementwise ops that XLA fuses into one kernel per frame batch; no
[pixels x geoms] tensor is ever formed. Ray directions are *not* normalised: primary rays use
d = u * x_cam + v * y_cam - z_cam, whose parameter t is the depth along the camera axis.
Every function returns t where the ray hits and `INF` where it misses (or t <= t_near).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

INF = jnp.inf
_TINY = 1e-20


def sqrt(x):
    """sqrt(max(x, 0)) through rsqrt, which GPUs evaluate in one fast (approximate) op,
    where `jnp.sqrt` compiles to the slower IEEE-rounded sequence."""
    y = jnp.maximum(x, 1e-30)
    return y * jax.lax.rsqrt(y)


def recip(x):
    """1 / x through rsqrt (fast on GPUs, ~1e-7 relative); NaN for x = 0, so callers only
    use it where a zero denominator must count as a miss (NaN compares false)."""
    r = jax.lax.rsqrt(x * x)
    return x * r * r


def dot(a, b):
    """Dot product of two component tuples."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _first(valid, t):
    return jnp.where(valid, t, INF)


def plane(o, d, size, t_near):
    """One-sided plane z = 0 (visible from z > 0), finite half extents size[0], size[1]."""
    t = -o[2] * recip(d[2])
    x = o[0] + t * d[0]
    y = o[1] + t * d[1]
    valid = (o[2] > 0) & (t > t_near) & (jnp.abs(x) <= size[0]) & (jnp.abs(y) <= size[1])
    return _first(valid, t)


def sphere(o, d, dd, inv_dd, radius, t_near):
    """Sphere of `radius` at the origin; `dd` = d.d and `inv_dd` = 1 / dd are shared."""
    b = dot(o, d)
    c = dot(o, o) - radius * radius
    disc = b * b - dd * c
    t = (-b - sqrt(disc)) * inv_dd
    return _first((disc >= 0) & (t > t_near), t)


def unit_sphere(o, d, t_near):
    """Unit sphere at the origin (an ellipsoid after scaling o and d by 1/size)."""
    dd = dot(d, d)
    return sphere(o, d, dd, recip(dd), 1.0, t_near)


def box(o, d, half, t_near):
    """Axis-aligned box with half sizes `half` (slab test)."""
    t_lo, t_hi = [], []
    for k in range(3):
        inv = 1.0 / d[k]
        t1 = (-half[k] - o[k]) * inv
        t2 = (half[k] - o[k]) * inv
        t_lo.append(jnp.minimum(t1, t2))
        t_hi.append(jnp.maximum(t1, t2))
    t_in = jnp.maximum(jnp.maximum(t_lo[0], t_lo[1]), t_lo[2])
    t_out = jnp.minimum(jnp.minimum(t_hi[0], t_hi[1]), t_hi[2])
    return _first((t_in <= t_out) & (t_in > t_near), t_in)


def _side(o, d, radius):
    """Infinite cylinder around z: (disc >= 0, near root t)."""
    a = d[0] * d[0] + d[1] * d[1]
    b = o[0] * d[0] + o[1] * d[1]
    c = o[0] * o[0] + o[1] * o[1] - radius * radius
    disc = b * b - a * c
    t = (-b - sqrt(disc)) * recip(jnp.maximum(a, _TINY))
    return disc >= 0, t


def capsule(o, d, dd, inv_dd, radius, half, t_near):
    """Capsule along z: cylinder |z| <= half plus hemispheres at z = +-half; dd = d.d."""
    ok, t = _side(o, d, radius)
    z = o[2] + t * d[2]
    on_side = jnp.abs(z) <= half
    # Outside the side band the ray can only meet the cap sphere on the side z points to.
    zc = jnp.where(z > 0, half, -half)
    oc = (o[0], o[1], o[2] - zc)
    b = dot(oc, d)
    c = dot(oc, oc) - radius * radius
    disc = b * b - dd * c
    t_cap = (-b - sqrt(disc)) * inv_dd
    t = jnp.where(on_side, t, t_cap)
    return _first(ok & (on_side | (disc >= 0)) & (t > t_near), t)


def cylinder(o, d, radius, half, t_near):
    """Closed cylinder along z with flat caps at z = +-half."""
    ok, t_side = _side(o, d, radius)
    z = o[2] + t_side * d[2]
    t_side = _first(ok & (jnp.abs(z) <= half) & (t_side > t_near), t_side)
    # The only cap a ray from outside can enter through is the one facing its origin.
    zc = jnp.where(o[2] > 0, half, -half)
    t_cap = (zc - o[2]) * recip(d[2])
    x = o[0] + t_cap * d[0]
    y = o[1] + t_cap * d[1]
    cap_ok = (x * x + y * y <= radius * radius) & (t_cap > t_near) & (jnp.abs(o[2]) > half)
    return jnp.minimum(t_side, _first(cap_ok, t_cap))


def triangle(o, d, v0, e1, e2, t_near):
    """Two-sided triangle (Moller-Trumbore) with vertex v0 and edges e1, e2."""
    p = (d[1] * e2[2] - d[2] * e2[1], d[2] * e2[0] - d[0] * e2[2], d[0] * e2[1] - d[1] * e2[0])
    det = dot(e1, p)
    inv = recip(det)
    s = (o[0] - v0[0], o[1] - v0[1], o[2] - v0[2])
    bu = dot(s, p) * inv
    q = (s[1] * e1[2] - s[2] * e1[1], s[2] * e1[0] - s[0] * e1[2], s[0] * e1[1] - s[1] * e1[0])
    bv = dot(d, q) * inv
    t = dot(e2, q) * inv
    return _first((bu >= 0) & (bv >= 0) & (bu + bv <= 1) & (t > t_near), t)
