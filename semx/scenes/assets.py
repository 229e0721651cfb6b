"""Textures and meshes that registry packages ship, read as package data.

* ``miniworld`` (Apache-2.0) ships real photographic textures (wood, marble, tiles, drywall,
  brick, concrete, ceiling tiles), framed portraits and a few meshes (office chair, office desk,
  barrel, potted tree). Its files are located through ``importlib.util.find_spec``, which finds
  the package folder without executing the package (miniworld imports pyglet/OpenGL on import).
* ``pybullet_data`` ships a table, a mug, a tray, a teddy, a duck and a ball.

When miniworld is not installed, :func:`texture_path` writes a procedural stand-in (a seeded
pattern with the same name) into a cache folder so that rooms still build and still show
structure to a keypoint detector; :func:`texture_source` then reports ``"procedural"``.
"""

from __future__ import annotations

import functools
import importlib.util
import os
import tempfile
import zlib
from pathlib import Path

import numpy as np

#: texture name → what it is used for (every name is a PNG in ``miniworld/textures``)
TEXTURES = {
    "wood_1": "floor, furniture", "wood_2": "floor, furniture", "wood_planks_1": "floor",
    "marble_1": "counters, floor", "marble_2": "counters, floor",
    "floor_tiles_bw_1": "kitchen/bathroom floor", "floor_tiles_white": "bathroom floor/wall",
    "drywall_1": "wall", "stucco_1": "wall", "brick_wall_1": "wall", "concrete_1": "wall, floor",
    "concrete_tiles_1": "floor", "ceiling_tiles_1": "ceiling", "ceiling_tile_noborder_1": "ceiling",
    "cardboard_1": "boxes", "white_1": "ceiling", "cinder_blocks_1": "wall",
}


@functools.lru_cache(maxsize=1)
def miniworld_dir() -> Path | None:
    """The installed miniworld package folder, found without importing miniworld."""
    try:
        spec = importlib.util.find_spec("miniworld")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    for loc in spec.submodule_search_locations:
        if (Path(loc) / "textures").is_dir():
            return Path(loc)
    return None


@functools.lru_cache(maxsize=1)
def pybullet_data_dir() -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath())


def texture_source() -> str:
    """``"miniworld"`` when real textures are available, else ``"procedural"``."""
    return "miniworld" if miniworld_dir() is not None else "procedural"


def texture_path(name: str) -> str:
    """A PNG file for texture ``name`` (real when miniworld is installed, else procedural)."""
    root = miniworld_dir()
    if root is not None:
        path = root / "textures" / f"{name}.png"
        if path.exists():
            return str(path)
    return _procedural_texture(name)


PORTRAITS = 24  # paintings in use: bounds the texture memory a process holds


def portrait_paths() -> list[str]:
    """Framed-painting images: the first ``PORTRAITS`` by name (machine independent)."""
    root = miniworld_dir()
    if root is None:
        return [_procedural_texture(f"portrait_{i}") for i in range(8)]
    return sorted(str(p) for p in (root / "textures" / "portraits").glob("*.png"))[:PORTRAITS]


def miniworld_mesh(name: str) -> tuple[str, str | None] | None:
    """``(obj_path, png_path or None)`` of a miniworld mesh, or None when unavailable."""
    root = miniworld_dir()
    if root is None:
        return None
    obj = root / "meshes" / f"{name}.obj"
    if not obj.exists():
        return None
    png = root / "meshes" / f"{name}.png"
    return str(obj), (str(png) if png.exists() else None)


@functools.cache
def obj_bounds(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds (min, max) of an OBJ file's vertices, in the file's own axes."""
    verts = []
    with open(path, encoding="utf-8", errors="ignore") as fh:
        for line in fh:
            if line.startswith("v "):
                verts.append([float(x) for x in line.split()[1:4]])
    arr = np.asarray(verts, dtype=np.float64)
    return arr.min(axis=0), arr.max(axis=0)


def _procedural_texture(name: str) -> str:
    """A seeded stand-in texture: value noise over a tile grid, cached as a PNG."""
    folder = Path(os.environ.get("SEMX_CACHE", Path(tempfile.gettempdir()) / "semx-textures"))
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.png"
    if path.exists():
        return str(path)
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    size = 256
    base = rng.integers(80, 220, size=3)
    coarse = rng.random((16, 16))
    noise = np.kron(coarse, np.ones((16, 16)))[:size, :size]
    fine = rng.random((size, size))
    img = base[None, None, :] * (0.75 + 0.2 * noise[..., None] + 0.1 * fine[..., None])
    img[:: 64, :, :] *= 0.6  # grout lines give corners to detect
    img[:, :: 64, :] *= 0.6
    import cv2

    cv2.imwrite(str(path), np.clip(img, 0, 255).astype(np.uint8)[..., ::-1])
    return str(path)
