"""What ``nbv-objects`` knows of objects: its detector's detections placed on its own map as
*sites* (label, position, best confidence, nearest distance looked at from), and what a pose
is worth for the objects it would bring into view (see :mod:`semx.baselines.nbv`). It reads
only what a detector reports: labels, confidences and boxes."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from semx.baselines.ownmap import SeenMap
from semx.baselines.views import ViewModel
from semx.perception.mapping import OCCUPIED, UNKNOWN
from semx.protocols import CameraIntrinsics, Frame, PluginContext

if TYPE_CHECKING:
    from semx.baselines.nbv import NbvParams


class ObjectSites:
    """The detector and the sites of ``nbv-objects`` (a base of :class:`~semx.baselines.nbv.NbvPolicy`)."""

    p: NbvParams
    seed: int
    camera: CameraIntrinsics | None
    map: SeenMap | None
    view: ViewModel | None
    obj_view: ViewModel | None
    scanned: np.ndarray | None
    sites: list[list[Any]]
    detector: Any
    _detector_for: Any

    def _detector_seed(self) -> int:
        from semx.seeding import derive

        return int(derive(self.seed, "nbv-objects-detector"))

    # -- the detector (nbv-objects) -------------------------------------------------------------

    def _ensure_detector(self, env: Any) -> Any:
        """The spec's detector, built once per env from its registry (None without one)."""
        if self.p.objects <= 0:
            return None
        if self._detector_for is env:
            return self.detector
        self._detector_for = env
        self.detector = None
        spec = getattr(env, "run_spec", None)
        registry = getattr(env, "registry", None)
        scene = getattr(env, "scene", None)
        if spec is None or registry is None or getattr(spec, "detector", None) is None:
            return None
        ctx = PluginContext(seed=self._detector_seed(), camera=self.camera)
        det = registry.create("detector", spec.detector.plugin, spec.detector.params, ctx, path="detector.params")
        if scene is not None and hasattr(scene, "object_classes"):
            det.set_vocabulary(scene.object_classes())  # the class catalogue, not the room's objects
        det.reset(self._detector_seed())
        self.detector = det
        return det

    def _place_detections(self, frame: Frame, camera: CameraIntrinsics, dets: list[Any]) -> None:
        """Each detection's box centre column and median depth in the box → a point on its map;
        detections of one label within ``2 · site_radius_m`` are one object (a *site*) keeping
        its best confidence and the nearest distance it was seen from. Instance ids are never
        read."""
        m = self.map
        assert m is not None
        depth = np.asarray(frame.depth, dtype=np.float64)
        h, w = depth.shape
        k = camera.resized(w, h)
        pose = frame.pose
        for d in dets:
            x0, y0, x1, y1 = (int(v) for v in d.bbox)
            x0, x1 = max(0, min(w - 1, x0)), max(1, min(w, x1))
            y0, y1 = max(0, min(h - 1, y0)), max(1, min(h, y1))
            patch = depth[y0:y1, x0:x1]
            patch = patch[np.isfinite(patch) & (patch < camera.far * 0.999)]
            if not patch.size:
                continue
            z = float(np.median(patch))
            u = 0.5 * (x0 + x1 - 1)
            left = (k.cx - u) * z / k.fx
            wx = pose.x + math.cos(pose.yaw) * z - math.sin(pose.yaw) * left
            wy = pose.y + math.sin(pose.yaw) * z + math.cos(pose.yaw) * left
            conf, dist = float(d.confidence), math.hypot(z, left)
            for site in self.sites:
                if site[0] == d.label and math.hypot(site[1] - wx, site[2] - wy) <= 2 * self.p.site_radius_m:
                    site[3], site[4] = max(site[3], conf), min(site[4], dist)
                    break
            else:
                self.sites.append([d.label, wx, wy, conf, dist])

    def _looked(self, x: float, y: float, yaw: float) -> None:
        """Every site in this frame's object view was looked at from here, detected or not:
        its nearest distance shrinks, so a pose that failed to show it better is not aimed at
        again."""
        assert self.obj_view is not None
        for site in self.sites:
            dx, dy = site[1] - x, site[2] - y
            dist = math.hypot(dx, dy)
            rel = (math.atan2(dy, dx) - yaw + math.pi) % (2 * math.pi) - math.pi
            if (abs(rel) <= self.obj_view.half_fov - 0.1 and dist <= self.obj_view.radius_m
                    and dist * math.cos(rel) >= self.obj_view.blind_m):
                site[4] = min(site[4], dist)

    def _object_weight(self) -> np.ndarray:
        """``objects`` per m² on occupied and unknown cells not yet scanned."""
        m = self.map
        assert m is not None and self.scanned is not None
        surface = (m.state == OCCUPIED) | (m.state == UNKNOWN)
        out: np.ndarray = np.where(surface & ~self.scanned, self.p.objects, 0.0)
        return out

    def _site_gain(self, pos: np.ndarray, yaw0: float) -> np.ndarray:
        """``(P, K)``: for each candidate pose, ``confidence_value`` times the confidence
        shortfall of every site it would see from nearer than ``closer`` times the nearest
        distance that site was looked at from (a nearer look is what raises confidence)."""
        assert self.obj_view is not None and self.view is not None
        K = self.view.headings
        out = np.zeros((len(pos), K))
        live = [s for s in self.sites if s[3] < self.p.confidence_target]
        if not live or self.p.confidence_value <= 0:
            return out
        sx = np.array([s[1] for s in live])
        sy = np.array([s[2] for s in live])
        value = self.p.confidence_value * (self.p.confidence_target - np.array([s[3] for s in live]))
        nearest = np.array([s[4] for s in live])
        dx, dy = sx[None, :] - pos[:, 0:1], sy[None, :] - pos[:, 1:2]
        dist = np.hypot(dx, dy)
        ok = (dist <= self.p.closer * nearest[None, :]) & (dist <= self.obj_view.radius_m)
        bearing = np.arctan2(dy, dx)
        for k in range(K):
            rel = (bearing - (yaw0 + k * self.view.rotation) + math.pi) % (2 * math.pi) - math.pi
            inside = ok & (np.abs(rel) <= self.view.half_fov - 0.1) & (dist * np.cos(rel) >= self.obj_view.blind_m)
            out[:, k] = (inside * value[None, :]).sum(axis=1)
        return out
