"""Textured meshes as OBJ files, for pybullet's EGL renderer.

pybullet's ``eglRendererPlugin`` draws meshes it loads from files but not meshes given to
``createVisualShape`` as vertex lists (it prints ``issue extracting mesh from COLLADA/STL file``
and draws nothing), and its ``changeVisualShape(textureUniqueId=...)`` hands the plugin's own
texture index to the GL renderer, which counts textures differently once any mesh file has
brought a texture of its own: the texture shown is then another one. So under EGL every
textured surface is an OBJ file whose material names its texture (``map_Kd``), and nothing is
retextured after it is built.

The files are written once per (geometry, texture) into a cache folder and reused across rooms,
resets and processes: the name is a hash of the content, written to a temporary name and
renamed into place, so env workers writing the same file at once never see half a file.
The folder is ``$SEMX_CACHE_DIR/meshes``, else ``$XDG_CACHE_HOME/semx/meshes`` (default
``~/.cache/semx/meshes``), else a folder under the system's temporary directory when those
cannot be written.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import tempfile
from pathlib import Path
from typing import Callable, Sequence

#: vertices, indices, uvs, normals of one mesh
Mesh = tuple[Sequence[Sequence[float]], Sequence[int], Sequence[Sequence[float]], Sequence[Sequence[float]]]


def _candidates() -> list[Path]:
    out = []
    if os.environ.get("SEMX_CACHE_DIR"):
        out.append(Path(os.environ["SEMX_CACHE_DIR"]) / "meshes")
    xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    out.append(Path(xdg) / "semx" / "meshes")
    out.append(Path(tempfile.gettempdir()) / f"semx-meshes-{os.getuid() if hasattr(os, 'getuid') else 0}")
    return out


@functools.cache
def cache_dir() -> Path:
    """The first of the candidate folders (see the module docstring) that can be written."""
    for folder in _candidates():
        try:
            folder.mkdir(parents=True, exist_ok=True)
            probe = folder / f".probe-{os.getpid()}"
            probe.write_text("")
            probe.unlink()
            return folder
        except OSError:
            continue
    raise OSError("no writable folder for semx's mesh cache; set SEMX_CACHE_DIR")


def _write_once(name: str, data: bytes | Callable[[], bytes], size: int) -> Path:
    """``cache_dir() / name``, written from ``data`` unless a file of ``size`` bytes is there
    (checked at every call: a cache folder cleared while semx runs is filled again)."""
    path = cache_dir() / name
    try:
        if path.stat().st_size == size:
            return path
    except OSError:
        pass
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{name}.")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data() if callable(data) else data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def _digest(*parts: bytes) -> str:
    h = hashlib.sha1()
    for part in parts:
        h.update(part)
        h.update(b"\0")
    return h.hexdigest()[:20]


@functools.cache
def _texture_name(texture: str) -> tuple[str, int]:
    data = Path(texture).read_bytes()
    return f"tex-{_digest(data)}{Path(texture).suffix.lower() or '.png'}", len(data)


def texture_file(texture: str) -> str:
    """A copy of the image ``texture`` in the cache folder; its file name, for ``map_Kd``
    (pybullet looks a material's textures up beside the OBJ file)."""
    name, size = _texture_name(texture)
    _write_once(name, lambda: Path(texture).read_bytes(), size)
    return name


@functools.cache
def _files(body: str, texture: str | None) -> tuple[str, bytes, str, bytes]:
    """``(obj name, obj bytes, mtl name, mtl bytes)`` of ``body`` with ``texture``."""
    key = _digest(body.encode(), (texture or "").encode())
    lines = ["newmtl semx", "Ka 1 1 1", "Kd 1 1 1", "Ks 0 0 0"]
    if texture is not None:
        lines.append(f"map_Kd {_texture_name(texture)[0]}")
    return f"{key}.obj", f"mtllib {key}.mtl\n{body}".encode(), f"{key}.mtl", ("\n".join(lines) + "\n").encode()


def with_material(body: str, texture: str | None) -> str:
    """The OBJ file of the OBJ text ``body`` (faces under ``usemtl semx``), its material showing
    ``texture`` (a file path); the path of the file, written if it is not there yet."""
    obj, obj_data, mtl, mtl_data = _files(body, texture)
    if texture is not None:
        texture_file(texture)
    _write_once(mtl, mtl_data, len(mtl_data))
    return str(_write_once(obj, obj_data, len(obj_data)))


def obj_text(mesh: Mesh) -> str:
    """OBJ text of ``mesh`` (one vertex per uv and normal, as pybullet's vertex lists are)."""
    verts, idx, uvs, normals = mesh
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in verts]
    lines += [f"vt {u:.6f} {v:.6f}" for u, v in uvs]
    lines += [f"vn {x:.6f} {y:.6f} {z:.6f}" for x, y, z in normals]
    lines.append("usemtl semx")
    for i in range(0, len(idx), 3):
        a, b, c = idx[i] + 1, idx[i + 1] + 1, idx[i + 2] + 1
        lines.append(f"f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}")
    return "\n".join(lines) + "\n"


def mesh_obj(mesh: Mesh, texture: str | None) -> str:
    """The OBJ file of ``mesh`` with ``texture`` as its material's image."""
    return with_material(obj_text(mesh), texture)


#: the faces of a box as corner indices (bit 0: +x, bit 1: +y, bit 2: +z), each with its axis and side
_BOX_FACES = (((0, 1, 3, 2), 2, -1), ((4, 5, 7, 6), 2, 1), ((0, 1, 5, 4), 1, -1), ((2, 3, 7, 6), 1, 1),
              ((0, 2, 6, 4), 0, -1), ((1, 3, 7, 5), 0, 1))


def _outward(quad: tuple[int, int, int, int], corners: list[tuple[float, float, float]], axis: int,
             side: int) -> list[int]:
    """The two triangles of ``quad``, wound counter-clockwise seen from outside the box."""
    a, b, c = (corners[i] for i in quad[:3])
    u = [b[k] - a[k] for k in range(3)]
    v = [c[k] - a[k] for k in range(3)]
    cross = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
    i, j, k, m = quad if cross[axis] * side > 0 else (quad[0], quad[3], quad[2], quad[1])
    return [i, j, k, i, k, m]


def box_obj(dims: tuple[float, float, float], texture: str) -> str:
    """A box of full sizes ``dims`` centred on the origin, textured like pybullet's own boxes.

    pybullet draws ``GEOM_BOX`` (with either renderer) as the convex hull of its corners, each
    corner's texture coordinate taken from its direction ``n``: ``u = atan2(n_x, n_z) / 2π + ½``,
    ``v = n_y / 2 + ½``, and its normal the same direction. The same corners, coordinates and
    normals are written here, so a textured box looks as it does in TinyRenderer."""
    return with_material(_box_body(dims), texture)


@functools.cache
def _box_body(dims: tuple[float, float, float]) -> str:
    hx, hy, hz = (d / 2 for d in dims)
    corners = [(hx if i & 1 else -hx, hy if i & 2 else -hy, hz if i & 4 else -hz) for i in range(8)]
    normals = []
    uvs = []
    for x, y, z in corners:
        r = math.sqrt(x * x + y * y + z * z) or 1.0
        nx, ny, nz = x / r, y / r, z / r
        normals.append((nx, ny, nz))
        uvs.append((math.atan2(nx, nz) / (2 * math.pi) + 0.5, ny * 0.5 + 0.5))
    idx: list[int] = []
    for quad, axis, side in _BOX_FACES:
        idx += _outward(quad, corners, axis, side)
    return obj_text((tuple(corners), tuple(idx), tuple(uvs), tuple(normals)))


def retextured_obj(obj_path: str, texture: str) -> str:
    """A copy of the OBJ file ``obj_path`` whose only material shows ``texture``."""
    return with_material(_retextured_body(obj_path), texture)


@functools.cache
def _retextured_body(obj_path: str) -> str:
    body = [line for line in Path(obj_path).read_text(errors="replace").splitlines()
            if not line.startswith(("mtllib", "usemtl"))]
    return "usemtl semx\n" + "\n".join(body) + "\n"
