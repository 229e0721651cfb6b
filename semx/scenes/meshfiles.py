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
import os
import tempfile
from pathlib import Path
from typing import Callable, Sequence

from semx.scenes import shading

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


#: pybullet's textured cube, measured in TinyRenderer (a ``GEOM_BOX`` with a texture whose red
#: and green channels encode its coordinates, each face fitted over 300 pixels, rms 0.001): each
#: face shows one quarter-by-quarter cell of the texture. Per face, by outward axis and side:
#: ``(u₀, (axis, slope)), (v₀, (axis, slope))``, so that at a corner ``c`` (coordinates ±½ of
#: the unit cube) ``u = u₀ + slope·c[axis]``, likewise ``v``; ``v`` counts image rows from the top.
_CUBE_UV: dict[tuple[int, int], tuple[tuple[float, tuple[int, float]], tuple[float, tuple[int, float]]]] = {
    (0, 1): ((0.125, (2, -0.25)), (0.625, (1, 0.25))),
    (0, -1): ((0.625, (1, 0.25)), (0.875, (2, -0.25))),
    (1, 1): ((0.125, (0, 0.25)), (0.875, (2, -0.25))),
    (1, -1): ((0.375, (0, 0.25)), (0.625, (2, 0.25))),
    (2, 1): ((0.875, (0, 0.25)), (0.875, (1, 0.25))),
    (2, -1): ((0.375, (0, -0.25)), (0.875, (1, 0.25))),
}


def box_obj(dims: tuple[float, float, float], texture: str | None,
            light: tuple[float, float, float] | None = None) -> str:
    """A box of full sizes ``dims`` centred on the origin, textured as pybullet textures its own
    boxes: each face flat-shaded (its own normal) and showing the cell of the texture that
    ``GEOM_BOX`` shows there (:data:`_CUBE_UV`), so a textured box looks under EGL as it does
    in TinyRenderer. With ``light`` (the light's direction in the box's frame) each face's
    normal is the one with which EGL shades it as TinyRenderer does
    (:func:`semx.scenes.shading.egl_normal`); without, the face's own."""
    return with_material(_box_body(dims, light), texture)


@functools.cache
def _box_body(dims: tuple[float, float, float], light: tuple[float, float, float] | None = None) -> str:
    verts: list[tuple[float, float, float]] = []
    uvs: list[tuple[float, float]] = []
    normals: list[tuple[float, float, float]] = []
    idx: list[int] = []
    for (axis, side), ((u0, (ua, us)), (v0, (va, vs))) in _CUBE_UV.items():
        a, b = (k for k in range(3) if k != axis)
        quad = []
        for sa, sb in ((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)):
            unit = [0.0, 0.0, 0.0]
            unit[axis], unit[a], unit[b] = 0.5 * side, sa, sb
            quad.append(len(verts))
            verts.append((unit[0] * dims[0], unit[1] * dims[1], unit[2] * dims[2]))
            uvs.append((u0 + us * unit[ua], 1.0 - (v0 + vs * unit[va])))  # OBJ's v counts from the bottom
            normal = [0.0, 0.0, 0.0]
            normal[axis] = float(side)
            n = (normal[0], normal[1], normal[2])
            normals.append(n if light is None else shading.egl_normal(n, light))
        # (a, b, axis) is right-handed when b follows a cyclically: the corners then run
        # counter-clockwise seen from +axis
        ccw_from_plus = (b - a) % 3 == 1
        i, j, k, m = quad if ccw_from_plus == (side > 0) else (quad[0], quad[3], quad[2], quad[1])
        idx += [i, j, k, i, k, m]
    return obj_text((tuple(verts), tuple(idx), tuple(uvs), tuple(normals)))


def retextured_obj(obj_path: str, texture: str) -> str:
    """A copy of the OBJ file ``obj_path`` whose only material shows ``texture``."""
    return with_material(_retextured_body(obj_path), texture)


@functools.cache
def _retextured_body(obj_path: str) -> str:
    body = [line for line in Path(obj_path).read_text(errors="replace").splitlines()
            if not line.startswith(("mtllib", "usemtl"))]
    return "usemtl semx\n" + "\n".join(body) + "\n"
