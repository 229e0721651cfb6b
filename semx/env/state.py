"""The paper's depth state: a depth frame reduced to ``N`` values in ``[0, 1]`` (``docs/state.md``).

The paper says only that the depth image is "spatially downsampled" to 128 values. Two readings
are offered (``env.state_reduction``):

* ``band`` (the default): the nearest depth of each of ``N`` column bins over the frame's central
  half band, rows ``[H/4, 3H/4)``. It sees walls and tall furniture, but loses an object of
  height ``h`` nearer than about ``3 − 2h`` m (a table inside 1.5 m): a blocked move can leave
  the state unchanged.
* ``obstacles``: the nearest depth of each column bin over the whole frame, among the returns
  the agent's body could run into: points between :data:`OBSTACLE_MIN_HEIGHT_M` (above rugs)
  and :data:`OBSTACLE_MAX_HEIGHT_M` (below every built-in room's ceiling) above the floor,
  each point's height back-projected from its depth through the camera model. Floor and
  ceiling are left out, so low furniture is read down to where it leaves the frame's bottom
  edge. A column with no such return reads ``depth_max``.
"""

from __future__ import annotations

import functools
from typing import Callable, Literal, cast

import numpy as np

from semx.protocols import CameraIntrinsics

StateReduction = Literal["band", "obstacles"]
REDUCTIONS: tuple[str, ...] = ("band", "obstacles")

#: ``obstacles`` ignores returns lower than this above the floor: the floor itself, and rugs (1.2 cm)
OBSTACLE_MIN_HEIGHT_M = 0.05
#: ``obstacles`` ignores returns higher than this: the ceiling (2.5–2.8 m in the built-in rooms)
OBSTACLE_MAX_HEIGHT_M = 2.0


def _bins(values: np.ndarray, n: int, depth_max: float) -> np.ndarray:
    """The nearest of each of ``n`` contiguous column bins, clipped to ``depth_max`` and scaled by it."""
    edges = np.linspace(0, values.shape[0], n + 1).astype(np.intp)[:-1]
    vec = np.minimum.reduceat(values, edges)
    return cast(np.ndarray, (np.clip(vec, 0.0, depth_max) / depth_max).astype(np.float32))


def depth_state(depth: np.ndarray, n: int, depth_max: float) -> np.ndarray:
    """The ``band`` reading: N column bins of the frame's central horizontal band.

    Rows ``[H/4, 3H/4)`` form the band; its columns are split into ``n`` contiguous bins of
    (nearly) equal width; each value is the nearest depth in its bin, clipped to ``depth_max``
    and divided by it. See ``docs/state.md``.
    """
    h, _ = depth.shape
    band = depth[h // 4 : max(h // 4 + 1, (3 * h) // 4)]
    return _bins(band.min(axis=0), n, depth_max)


@functools.lru_cache(maxsize=16)
def _row_slopes(camera: CameraIntrinsics, height: int) -> np.ndarray:
    """Per image row, metres of height per metre of z-depth above the camera (level camera).

    TinyRenderer samples row ``r`` along the ray through the row's lower edge, ``(r + 1 − H/2)/f``
    below the horizon (``docs/state.md``, measured; EGL is aligned to it), half a pixel below
    :attr:`CameraIntrinsics.cy`'s pixel centre: the rays here are the renderer's."""
    k = camera.resized(camera.width, height) if camera.height != height else camera
    rows = np.arange(height, dtype=np.float32)
    return ((height / 2.0 - 1.0 - rows) / k.fy).astype(np.float32)[:, None]


def obstacle_state(depth: np.ndarray, n: int, depth_max: float, camera: CameraIntrinsics) -> np.ndarray:
    """The ``obstacles`` reading: N column bins of the nearest return the body could hit, over the
    whole frame (see the module doc)."""
    heights = camera.height_m + depth * _row_slopes(camera, depth.shape[0])
    hit = (heights > OBSTACLE_MIN_HEIGHT_M) & (heights < OBSTACLE_MAX_HEIGHT_M)
    nearest = np.where(hit, depth, np.float32(np.inf)).min(axis=0)
    return _bins(np.where(np.isfinite(nearest), nearest, np.float32(depth_max)), n, depth_max)


def state_reducer(reduction: str, n: int, depth_max: float,
                  camera: CameraIntrinsics) -> Callable[[np.ndarray], np.ndarray]:
    """The function from a depth frame to the state vector for ``reduction``."""
    if reduction == "band":
        return lambda depth: depth_state(depth, n, depth_max)
    if reduction == "obstacles":
        return lambda depth: obstacle_state(depth, n, depth_max, camera)
    raise ValueError(f"state reduction {reduction!r} is not one of {', '.join(REDUCTIONS)}")
