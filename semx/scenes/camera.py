"""The camera of a :class:`~semx.scenes.world.BulletWorld`: view and projection matrices, one
``getCameraImage`` call per frame, and the frame built from its buffers (RGB, metric depth,
instance ids, the ground truth of the objects in view), vectorised NumPy throughout."""

from __future__ import annotations

import math
from typing import Any, Sequence

import cv2
import numpy as np

from semx.protocols import CameraIntrinsics, Frame, Pose, VisibleObject
from semx.scenes.layout import RoomLayout
from semx.scenes.shading import TINY_AMBIENT, TINY_DIFFUSE



class CameraView:
    """Rendering a pose in :attr:`client` (a base of :class:`~semx.scenes.world.BulletWorld`)."""

    p: Any
    client: int
    camera: CameraIntrinsics
    renderer: str
    layout: RoomLayout | None
    bodies: dict[int, int]
    structure: dict[str, int]
    light_direction: tuple[float, float, float]
    segmentation: bool
    _renderer_flag: int
    _proj: Sequence[float]
    _frame_proj: Sequence[float]
    _lut: np.ndarray
    _keys: tuple[np.ndarray, np.ndarray]
    _rows: np.ndarray
    _cols: np.ndarray
    _no_seg: np.ndarray

    def _index(self) -> None:
        """The body uid → instance id table that turns segmentation into instance ids."""
        top = max([*self.bodies.values(), *self.structure.values()]) + 2
        self._lut = np.full(top + 1, -1, dtype=np.int32)
        for iid, uid in self.bodies.items():
            self._lut[uid + 1] = iid
        stride = len(self._lut) + 1
        self._keys = (self._rows.ravel() * stride, self._cols.ravel() * stride)

    def view_matrix(self, pose: Pose, height: float | None = None) -> tuple[float, ...]:
        h = self.camera.height_m if height is None else height
        fx, fy = math.cos(pose.yaw), math.sin(pose.yaw)
        matrix: tuple[float, ...] = self.p.computeViewMatrix(
            [pose.x, pose.y, h], [pose.x + fx, pose.y + fy, h], [0, 0, 1], physicsClientId=self.client)
        return matrix

    def render_raw(self, view: Sequence[float], proj: Sequence[float] | None = None, width: int | None = None,
                   height: int | None = None, segmentation: bool = True) -> tuple[Any, Any, Any]:
        """One ``getCameraImage`` call: ``(rgba, depth buffer, seg)``; without ``segmentation``
        the renderer skips that channel (``ER_NO_SEGMENTATION_MASK``) and ``seg`` is meaningless."""
        w = width or self.camera.width
        h = height or self.camera.height
        out = self.p.getCameraImage(
            w, h, view, self._frame_proj if proj is None and (w, h) == (self.camera.width, self.camera.height)
            else self._aligned(proj or self._proj, w, h), renderer=self._renderer_flag, shadow=0,
            lightDirection=list(self.light_direction), lightAmbientCoeff=TINY_AMBIENT, lightDiffuseCoeff=TINY_DIFFUSE,
            lightSpecularCoeff=0.0, flags=0 if segmentation else self.p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self.client,
        )
        return out[2], out[3], out[4]

    def _aligned(self, proj: Sequence[float], width: int, height: int) -> Sequence[float]:
        """``proj`` as the renderer in use needs it to put a pixel where TinyRenderer puts it.

        TinyRenderer and OpenGL sample a pixel half a pixel apart, so the same projection gives
        EGL images shifted by half a pixel (a depth difference of 5 mm at the median, and
        silhouettes one pixel off on one side). Shifting EGL's projection by half a pixel in
        each axis aligns the two: the median depth difference falls to 0.1 mm and the
        segmentations agree on 99.9+ % of pixels (``tests/scenes/test_render_parity.py``)."""
        if self.renderer != "egl":
            return proj
        shifted = list(proj)
        shifted[8] -= 1.0 / width  # x_ndc and y_ndc move by -1/size: half a pixel left and down
        shifted[9] -= 1.0 / height
        return shifted

    def frame(self, pose: Pose, collided: bool, scene_id: str) -> Frame:
        rgba, zbuf, seg = self.render_raw(self.view_matrix(pose), segmentation=self.segmentation)
        cam = self.camera
        h, w = cam.height, cam.width
        rgb = cv2.cvtColor(np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4), cv2.COLOR_RGBA2RGB)  # a new array
        zbuf = np.asarray(zbuf, dtype=np.float32).reshape(h, w)
        near, far = np.float32(cam.near), np.float32(cam.far)
        depth = (far * near) / (far - (far - near) * zbuf)  # GL depth buffer → metres along the axis
        if not self.segmentation:
            return Frame(rgb=rgb, depth=depth, seg=self._no_seg, pose=pose, collided=collided, objects=[],
                         scene_id=scene_id, camera=cam)
        seg_arr = np.asarray(seg, dtype=np.int32).reshape(h, w)
        inst = np.take(self._lut, seg_arr + 1)  # seg holds body uids (< len(lut) - 1) or -1
        return Frame(rgb=rgb, depth=depth, seg=inst, pose=pose, collided=collided,
                     objects=self.visible_objects(inst, depth), scene_id=scene_id, camera=cam)

    def visible_objects(self, inst: np.ndarray, depth: np.ndarray) -> list[VisibleObject]:
        """Ground truth of the instances in ``inst``, vectorised over the whole frame."""
        layout = self.layout
        if layout is None or not layout.objects:
            return []
        n = len(self._lut)  # instance ids < number of objects < len(lut)
        flat = inst.ravel() + 1
        h, w = inst.shape
        # pixels per instance and row, and per instance and column, via one bincount each (no
        # per-id scans); the pixel counts are the row counts summed
        row_keys, col_keys = self._keys
        per_row = np.bincount(row_keys + flat, minlength=h * (n + 1)).reshape(h, n + 1)
        counts = per_row.sum(axis=0)
        ids = np.nonzero(counts[1:])[0]
        if ids.size == 0:
            return []
        rows = per_row.T > 0
        cols = np.bincount(col_keys + flat, minlength=w * (n + 1)).reshape(w, n + 1).T > 0
        # median depth on a stride-2 subsample (a quarter of the work); exact for small objects
        sub_i = inst[::2, ::2]
        sub_d = depth[::2, ::2]
        labels = {o.instance_id: o.label for o in layout.objects}
        out = []
        for iid in ids.tolist():
            r = np.flatnonzero(rows[iid + 1])
            cidx = np.flatnonzero(cols[iid + 1])
            y0, y1, x0, x1 = int(r[0]), int(r[-1]) + 1, int(cidx[0]), int(cidx[-1]) + 1
            d = sub_d[sub_i == iid]
            if d.size < 8:
                d = depth[inst == iid]
            dist = float(np.median(d))
            pixels = int(counts[iid + 1])
            out.append(VisibleObject(
                instance_id=iid, label=labels.get(iid, "unknown"), pixels=pixels, distance=dist,
                bbox=(x0, y0, x1, y1), total_pixels=pixels,
                truncated=x0 == 0 or y0 == 0 or x1 == w or y1 == h,
            ))
        return out
