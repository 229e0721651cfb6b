"""``scene-oracle``: an offline, deterministic stand-in for the VLM built on privileged data.

This is **not a VLM**. It reads the simulator's ground truth in ``VlmRequest.frame`` (instance
labels, depth, pose) that a real VLM never sees, and computes a common-sense proxy of
"how desirable is this view to explore". CPU training uses it when no VLM server is at hand;
results obtained with it must be reported as such.

The score combines three parts, each in [0, 1]:

* ``s_new``: object classes in view (at least ``min_object_fraction`` of the frame) that this
  backend has not reported yet this episode, ``min(n_new, new_classes_cap) / new_classes_cap``;
* ``s_open``: open space ahead, ``min(1, median depth of the central window / open_depth_m)``
  (the window is the middle third of columns and rows, where a doorway or corridor shows);
* ``s_unexplored``: how much floor not yet covered is in view: of the floor cells (``cell_m``
  squares) under a 16×12 grid of back-projected depth samples, those that no earlier query of
  this episode has covered, ``min(1, n / unexplored_cells_cap)``; a near wall shows few cells,
  an open room many.

The raw desirability is their weighted mean, ``raw = (w_new·s_new + w_open·s_open +
w_unexplored·s_unexplored) / (w_new + w_open + w_unexplored)`` in [0, 1], and the score is
calibrated to the views an agent meets by a piecewise-linear map through three raw values:
``raw_low`` scores −1, ``center`` scores 0 and ``raw_high`` scores +1 (clipped beyond). Their
defaults were measured with ``python benchmarks/oracle_calibration.py`` (``docs/vlm.md``): the
10th percentile, the median and the 90th percentile of the raw value of the views that a random
policy queries on the ``train`` rooms. So on such views the score spreads over the whole of
−1…+1, and a view that shows unseen objects or floor not yet covered by a query scores +1.
``raw_low: 0, center: 0.5, raw_high: 1`` is the uncalibrated map ``SC = 2·raw − 1``.

The per-episode memory (classes reported, cells covered) is cleared by ``reset``. No randomness:
the same frames in the same order give the same scores.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np
from pydantic import Field, model_validator

from semx.config.base import PluginParams
from semx.protocols import CameraIntrinsics, Frame, PluginContext, VlmRequest, VlmResult

#: raw values scored -1, 0 and +1: the 10th, 50th and 90th percentiles measured by
#: ``python benchmarks/oracle_calibration.py`` (docs/vlm.md)
CALIBRATION = (0.03, 0.14, 0.78)


class SceneOracleBackend:
    """Privileged common-sense proxy for the VLM score (see the module docstring)."""

    class Params(PluginParams):
        w_new: float = Field(0.4, ge=0.0, le=10.0, description="Weight of new object classes in view.")
        w_open: float = Field(0.3, ge=0.0, le=10.0, description="Weight of open space ahead.")
        w_unexplored: float = Field(0.3, ge=0.0, le=10.0, description="Weight of not-yet-covered floor in view.")
        new_classes_cap: int = Field(2, ge=1, le=100, description="New classes at which s_new saturates.")
        min_object_fraction: float = Field(
            0.002, ge=0.0, le=1.0, description="Smallest visible share of the frame an object must cover to count."
        )
        open_depth_m: float = Field(3.0, gt=0.0, le=100.0, description="Median depth ahead at which s_open saturates.")
        cell_m: float = Field(0.5, gt=0.0, le=10.0, description="Floor cell size of the coverage memory, metres.")
        unexplored_cells_cap: int = Field(
            12, ge=1, le=10_000, description="New floor cells in view at which s_unexplored saturates."
        )
        fov_deg: float = Field(
            90.0, gt=10.0, lt=170.0, description="Vertical FOV used when neither frame nor context has a camera."
        )
        raw_low: float = Field(
            CALIBRATION[0], ge=0.0, le=1.0,
            description="Raw desirability that scores -1 (calibrated: 10th percentile on random-policy views).",
        )
        center: float = Field(
            CALIBRATION[1], ge=0.0, le=1.0,
            description="Raw desirability that scores 0 (calibrated: the median on random-policy views).",
        )
        raw_high: float = Field(
            CALIBRATION[2], ge=0.0, le=1.0,
            description="Raw desirability that scores +1 (calibrated: 90th percentile on random-policy views).",
        )

        @model_validator(mode="after")
        def _weights(self) -> SceneOracleBackend.Params:
            if self.w_new + self.w_open + self.w_unexplored <= 0:
                raise ValueError("at least one of w_new, w_open, w_unexplored must be positive")
            if not self.raw_low < self.center < self.raw_high:
                raise ValueError(f"need raw_low < center < raw_high, got {self.raw_low}, {self.center}, {self.raw_high}")
            return self

    backend_name = "scene-oracle"
    model = "privileged-proxy-v1"

    def __init__(self, params: SceneOracleBackend.Params, ctx: PluginContext | None = None):
        self.params = params
        self.ctx = ctx or PluginContext()
        self._queries = 0
        self._failures = 0
        self.reset(self.ctx.seed)

    def __repr__(self) -> str:
        return f"SceneOracleBackend({self.params!r})"

    def reset(self, seed: int) -> None:
        self.seen_classes: set[str] = set()
        self.cells: set[tuple[int, int]] = set()

    def stats(self) -> Mapping[str, float]:
        return {
            "queries": float(self._queries),
            "ok": float(self._queries - self._failures),
            "failures": float(self._failures),
            "retries": 0.0,
            "prompt_tokens": 0.0,
            "completion_tokens": 0.0,
            "cost_usd": 0.0,
            "latency_mean_s": 0.0,
        }

    def query(self, request: VlmRequest) -> VlmResult:
        self._queries += 1
        frame = request.frame
        if frame is None or frame.depth is None:
            self._failures += 1
            return VlmResult(ok=False, error="no_frame", reason="scene-oracle needs VlmRequest.frame")
        raw, parts = self.raw_score(frame)
        sc = self.calibrate(raw)
        reason = (
            f"privileged proxy: new classes {parts['new'] or 'none'}; open ahead {parts['open']:.2f} "
            f"(median depth {parts['ahead_m']:.2f} m); unexplored {parts['unexplored']:.2f}"
        )
        return VlmResult(ok=True, score=sc, reason=reason)

    def calibrate(self, raw: float) -> float:
        """The score in [-1, 1] of a raw desirability (piecewise linear, see the module doc)."""
        p = self.params
        if raw >= p.center:
            sc = (raw - p.center) / (p.raw_high - p.center)
        else:
            sc = (raw - p.center) / (p.center - p.raw_low)
        return float(min(1.0, max(-1.0, sc)))

    def raw_score(self, frame: Frame) -> tuple[float, dict[str, Any]]:
        """The uncalibrated desirability in [0, 1] and its parts; updates the episode's memory."""
        p = self.params
        h, w = frame.depth.shape[:2]
        min_px = p.min_object_fraction * h * w
        in_view = {o.label for o in frame.objects if o.pixels >= max(1.0, min_px)}
        new = sorted(in_view - self.seen_classes)
        self.seen_classes |= in_view
        s_new = min(len(new), p.new_classes_cap) / p.new_classes_cap

        window = frame.depth[h // 3 : max(h // 3 + 1, 2 * h // 3), w // 3 : max(w // 3 + 1, 2 * w // 3)]
        window = window[np.isfinite(window)]
        ahead = float(np.median(window)) if window.size else 0.0
        s_open = min(1.0, max(0.0, ahead / p.open_depth_m))

        cells = self._cells_in_view(frame)
        s_unexplored = min(1.0, len(cells - self.cells) / p.unexplored_cells_cap)
        self.cells |= cells

        total = p.w_new + p.w_open + p.w_unexplored
        raw = (p.w_new * s_new + p.w_open * s_open + p.w_unexplored * s_unexplored) / total
        return float(raw), {"new": new, "s_new": s_new, "open": s_open, "ahead_m": ahead,
                            "unexplored": s_unexplored}

    def _cells_in_view(self, frame: Frame) -> set[tuple[int, int]]:
        cam: CameraIntrinsics | None = frame.camera or self.ctx.camera
        depth = frame.depth
        h, w = depth.shape[:2]
        k = cam.resized(w, h) if cam else CameraIntrinsics(w, h, self.params.fov_deg)
        far = cam.far if cam else math.inf
        us = np.linspace(0, w - 1, 16).round().astype(int)
        vs = np.linspace(0, h - 1, 12).round().astype(int)
        uu, vv = np.meshgrid(us, vs)
        z = depth[vv, uu].astype(np.float64).ravel()
        right = (uu.ravel() - k.cx) * z / k.fx
        ok = np.isfinite(z) & (z > 0) & (z < far * 0.999)
        if not ok.any():
            return set()
        z, right = z[ok], right[ok]
        c, s = math.cos(frame.pose.yaw), math.sin(frame.pose.yaw)
        wx = frame.pose.x + z * c + right * s
        wy = frame.pose.y + z * s - right * c
        keys = np.floor(np.stack([wx, wy], axis=1) / self.params.cell_m).astype(np.int64)
        return set(map(tuple, keys.tolist()))
