"""The two renderers' lighting, and the EGL shell shaded as TinyRenderer shades it.

TinyRenderer shades a texel by ``ambient + diffuse·max(0, n·l)`` (:data:`TINY_AMBIENT`,
:data:`TINY_DIFFUSE`; no specular, no shadow): 0.70 to 1.0. pybullet's EGL plugin, with the
shadow pass semx switches off (:mod:`semx.scenes.rendering`), ignores those coefficients and
shades ``0.75 + 0.25·(n·l)`` for every normal (:func:`egl_shade`, checked on a white quad by
``tests/scenes/test_shading.py``): 0.50 to 1.0. So a face turned away from the light is 0.70
under TinyRenderer and down to 0.50 under EGL, and a bare wall or the ceiling shows its
texture with other contrast under each.

The room's shell (floor, ceiling, walls) and every box of its furniture are OBJ files under
EGL, planar faces with normals of semx's choosing. Since EGL's range holds TinyRenderer's,
:func:`egl_normal` turns each face's normal towards or away from the light until EGL gives the
face TinyRenderer's brightness; TinyRenderer's own frames do not change. The files depend on
the light (and a box's on its turn), so a world rebuilds them when domain randomisation moves
the light or turns an object. Cylinders, spheres and meshes from files keep their own normals.
"""

from __future__ import annotations

import math

Vec = tuple[float, float, float]

#: TinyRenderer's light: ``ambient + diffuse·max(0, n·l)`` times the texel, chosen to bring its
#: shading near EGL's on the furniture (whose normals semx does not set) and the keypoints the
#: geometric reward counts with it: fitted on ten rooms outside the parity test's (ORB counts
#: within 15 % on 92 % of frames, against 78 % with the earlier 0.55 / 0.55 / 0.02 specular)
TINY_AMBIENT = 0.7
TINY_DIFFUSE = 0.3

#: EGL's shading of a face: ``EGL_MID + EGL_SLOPE·(n·l)``
EGL_MID, EGL_SLOPE = 0.75, 0.25


def _unit(v: Vec) -> Vec:
    r = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (v[0] / r, v[1] / r, v[2] / r) if r > 0 else (0.0, 0.0, 1.0)


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def tiny_shade(normal: Vec, light: Vec) -> float:
    """TinyRenderer's brightness of a face with ``normal`` under the directional ``light``."""
    return TINY_AMBIENT + TINY_DIFFUSE * max(0.0, _dot(_unit(normal), _unit(light)))


def egl_shade(normal: Vec, light: Vec) -> float:
    """EGL's brightness of a face with ``normal`` under the directional ``light``."""
    return EGL_MID + EGL_SLOPE * _dot(_unit(normal), _unit(light))


def egl_normal(normal: Vec, light: Vec) -> Vec:
    """The normal with which EGL shades a face of ``normal`` as TinyRenderer does under ``light``.

    It has ``n·l = (t − 0.75) / 0.25`` for TinyRenderer's brightness ``t`` of the face, and stays
    in the plane of the true normal and the light, so it is the nearest such normal."""
    n, d = _unit(normal), _unit(light)
    c = (tiny_shade(n, d) - EGL_MID) / EGL_SLOPE  # in [-0.2, 1]: TinyRenderer's range lies in EGL's
    side = (n[0] - _dot(n, d) * d[0], n[1] - _dot(n, d) * d[1], n[2] - _dot(n, d) * d[2])
    if math.sqrt(_dot(side, side)) < 1e-9:  # the normal is along the light: any square direction
        side = (d[1], -d[0], 0.0) if abs(d[2]) < 0.9 else (0.0, d[2], -d[1])
    u = _unit(side)
    s = math.sqrt(max(0.0, 1.0 - c * c))
    return (c * d[0] + s * u[0], c * d[1] + s * u[1], c * d[2] + s * u[2])
