"""Render options: one frozen, hashable dataclass used both when building and when rendering."""

from __future__ import annotations

import dataclasses

from rzjax import validate

# Largest image side accepted by `render`: bigger frames are almost certainly a units mistake
# (the per-frame working set grows with H*W, see docs/render.md).
MAX_RESOLUTION = 4096

_HEADLIGHT_MODES = ("auto", "on", "off")
_UNSUPPORTED_MODES = ("error", "skip")


@dataclasses.dataclass(frozen=True)
class RenderOptions:
    """Static render settings (hashable, so usable as a `jit` static argument).

    Attributes:
      shadows: hard shadows from the first shadow-casting model light.
      supersample: 1 (off) or 2 (2x2 samples per pixel, averaged).
      ambient: global ambient intensity added on top of the lights' own ambient terms.
      specular: scale on the material specular term (MuJoCo's default material has 0.5).
      headlight: "auto" (a camera-attached light only when the model has no active light),
        "on" or "off". Intensities come from the model's `visual/headlight`.
      geom_groups: geom groups drawn (MuJoCo draws 0, 1, 2 by default).
      background: RGB in [0, 1] for rays that hit nothing.
      textures: sample 2-D material textures (e.g. a builtin checker) on planes.
      checker_floor: procedural checker on planes that have no texture.
      checker_size: edge length (m) of one procedural checker square.
      max_triangles: budget of mesh triangles (brute-force ray casting, see docs/render.md).
      unsupported: what to do with geom types the renderer cannot draw (hfield, sdf):
        "error" (raise in `build_scene`) or "skip".
    """

    shadows: bool = True
    supersample: int = 1
    ambient: float = 0.15
    specular: float = 0.5
    headlight: str = "auto"
    geom_groups: tuple[int, ...] = (0, 1, 2)
    background: tuple[float, float, float] = (0.0, 0.0, 0.0)
    textures: bool = True
    checker_floor: bool = False
    checker_size: float = 0.25
    max_triangles: int = 4096
    unsupported: str = "error"

    def __post_init__(self):
        validate.check_fields(self, RULES)  # sequences become tuples: the value stays hashable


# What every field allows beyond its type (rzjax.validate; tests keep the table complete).
RULES = {
    "supersample": validate.one_of((1, 2)),
    "ambient": validate.at_least(0),
    "specular": validate.at_least(0),
    "headlight": validate.one_of(_HEADLIGHT_MODES),
    "geom_groups": validate.each(validate.between(0, 5)),
    "background": validate.each(validate.between(0, 1)),
    "checker_size": validate.above(0),
    "max_triangles": validate.at_least(0),
    "unsupported": validate.one_of(_UNSUPPORTED_MODES),
}
