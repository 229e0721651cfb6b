"""The room's shell (floor, ceiling, walls) as meshes: vertex lists for TinyRenderer, OBJ files
for EGL, built once per geometry.

The shell is built of quads at most :data:`SHELL_QUAD_M` on a side (see :func:`_cuts`), with one
texture repeat per :data:`FLOOR_TILE_M`, :data:`CEILING_TILE_M` or :data:`WALL_TILE_M` metres.
"""

from __future__ import annotations

import functools
import itertools
import math
from typing import Any

from semx.scenes import meshfiles, shading

WALL_TILE_M = 1.2  # one texture repeat per this many metres on walls
FLOOR_TILE_M = 1.0
CEILING_TILE_M = 1.2


#: the room's shell (floor, ceiling, walls) is built of quads at most this many metres on a side
SHELL_QUAD_M = 1.0


def _cuts(a: float, b: float, step: float) -> list[float]:
    """``a``, ``b`` and evenly spaced cuts between them, no piece longer than ``step``.

    TinyRenderer tests every pixel of a triangle's screen bounding box, and a large triangle that
    reaches behind the camera spans the whole screen; metre-sized quads keep those boxes tight
    (the image is the same: texture coordinates run on across the cuts)."""
    n = max(1, math.ceil((b - a) / step - 1e-9))
    return [a + (b - a) * i / n for i in range(n + 1)]


#: vertices, indices, uvs, normals of one mesh
Mesh = tuple[list[list[float]], list[int], list[list[float]], list[list[float]]]


# pybullet's createVisualShape keeps a reference to every vertex, uv and normal list it is given
# and never lets go, even after resetSimulation (tracemalloc shows the lists of every build
# alive), so a shell rebuilt from new lists at every room switch grows the process without end.
# Built once per shell geometry and handed over again at every build, the same lists are all
# that is ever held: the memory is bounded by the number of distinct rooms
# (benchmarks/env_step.py's soak).
@functools.cache
def surface_mesh(rects: tuple[tuple[float, float, float, float], ...], z: float, up: bool, tile: float,
                 quad: float) -> Mesh:
    """The floor (``up``) or ceiling at height ``z`` over ``rects``, in quads at most ``quad`` on
    a side, with one texture repeat per ``tile`` metres."""
    verts: list[list[float]] = []
    uvs: list[list[float]] = []
    normals: list[list[float]] = []
    idx: list[int] = []
    for rx0, ry0, rx1, ry1 in rects:
        for x0, x1 in itertools.pairwise(_cuts(rx0, rx1, quad)):
            for y0, y1 in itertools.pairwise(_cuts(ry0, ry1, quad)):
                b = len(verts)
                verts += [[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]]
                uvs += [[x0 / tile, y0 / tile], [x1 / tile, y0 / tile], [x1 / tile, y1 / tile], [x0 / tile, y1 / tile]]
                normals += [[0, 0, 1 if up else -1]] * 4
                idx += [b, b + 1, b + 2, b, b + 2, b + 3] if up else [b, b + 2, b + 1, b, b + 3, b + 2]
    return verts, idx, uvs, normals


@functools.cache
def walls_mesh(walls: tuple[tuple[tuple[float, float], tuple[float, float], tuple[float, float]], ...],
               height: float, quad: float) -> Mesh:
    """The walls ``(start, end, inward normal)`` up to ``height``, in quads at most ``quad`` on a
    side; the texture runs on around the room, one repeat per :data:`WALL_TILE_M`."""
    verts: list[list[float]] = []
    uvs: list[list[float]] = []
    normals: list[list[float]] = []
    idx: list[int] = []
    run = 0.0
    for (x0, y0), (x1, y1), (nx, ny) in walls:
        length = math.hypot(x1 - x0, y1 - y0)
        for s0, s1 in itertools.pairwise(_cuts(0.0, length, quad)):  # metres along the wall
            a0, a1 = s0 / length, s1 / length
            ax, ay = x0 + (x1 - x0) * a0, y0 + (y1 - y0) * a0
            bx, by = x0 + (x1 - x0) * a1, y0 + (y1 - y0) * a1
            u0, u1 = (run + s0) / WALL_TILE_M, (run + s1) / WALL_TILE_M
            for z0, z1 in itertools.pairwise(_cuts(0.0, height, quad)):
                b = len(verts)
                verts += [[ax, ay, z0], [bx, by, z0], [bx, by, z1], [ax, ay, z1]]
                v0, v1 = z0 / WALL_TILE_M, z1 / WALL_TILE_M
                uvs += [[u0, v0], [u1, v0], [u1, v1], [u0, v1]]
                normals += [[nx, ny, 0]] * 4
                idx += [b, b + 2, b + 1, b, b + 3, b + 2]
        run += length
    return verts, idx, uvs, normals


MeshKey = tuple[str, tuple[Any, ...]]


def shell_obj(mesh_key: MeshKey, texture: str, light: tuple[float, float, float]) -> str:
    """The shell piece ``mesh_key`` (``("surface", args of surface_mesh)`` or ``("walls", args of
    walls_mesh)``) as an OBJ file for EGL, each face's normal replaced by the one with which EGL
    shades it as TinyRenderer does under ``light`` (:func:`semx.scenes.shading.egl_normal`)."""
    return meshfiles.with_material(_shell_text(mesh_key, light), texture)


@functools.cache
def _shell_text(mesh_key: MeshKey, light: tuple[float, float, float]) -> str:
    kind, args = mesh_key
    verts, idx, uvs, normals = surface_mesh(*args) if kind == "surface" else walls_mesh(*args)
    shaded: dict[tuple[float, ...], list[float]] = {}
    for n in normals:
        key = tuple(n)
        if key not in shaded:
            shaded[key] = [round(v, 6) for v in shading.egl_normal((n[0], n[1], n[2]), light)]
    return meshfiles.obj_text((verts, idx, uvs, [shaded[tuple(n)] for n in normals]))
