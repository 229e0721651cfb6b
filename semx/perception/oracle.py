"""``oracle-seg``: a detector built on the simulator's segmentation ground truth.

Labels, boxes and instance ids come from ``Frame.objects`` (which the scene computes from
``Frame.seg``), so what is found is always right; *whether* it is found and *how confident* the
detector is follow a documented model of how real detectors degrade, so confidence statistics
look like a real detector's rather than being all 1.0.

For an object with ``pixels`` visible pixels in an ``H×W`` frame, median depth ``d`` metres and
``total_pixels`` unoccluded pixels (``pixels`` when unknown)::

    f_area  = 1 - exp(-(pixels / (H·W)) / area_scale)       # small in the image -> unsure
    f_dist  = 1 / (1 + (d / distance_half_m) ** 2)          # far away -> unsure (0.5 at d_half)
    f_occl  = (pixels / total_pixels) ** occlusion_power    # partly hidden -> unsure
    f_trunc = truncation_factor if the box touches the frame edge else 1
    clean   = max_confidence · f_area · f_dist · f_occl · f_trunc
    conf    = clip(clean + N(0, noise_std), 0, 1)

The object is reported when ``pixels >= min_pixels``, ``d <= max_distance_m`` and
``conf >= report_threshold``; small or far objects therefore have low clean confidence and are
missed often (the noise decides), as with a real detector's score threshold. The noise comes
from a NumPy generator seeded with ``PluginContext.seed`` and re-seeded by ``reset(seed)``.
If a vocabulary is set, only its classes are reported (an open-vocabulary detector finds only
what it is asked for).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from pydantic import Field

from semx.config.base import PluginParams
from semx.protocols import Detection, Frame, PluginContext, VisibleObject


class OracleSegDetector:
    """Ground-truth detections with a realistic confidence and miss model."""

    class Params(PluginParams):
        max_confidence: float = Field(0.95, gt=0.0, le=1.0, description="Confidence of a large, near, whole object.")
        area_scale: float = Field(
            0.01, gt=0.0, le=1.0, description="Visible share of the frame at which f_area = 1 - 1/e."
        )
        distance_half_m: float = Field(5.0, gt=0.0, le=1000.0, description="Distance at which f_dist = 0.5.")
        occlusion_power: float = Field(1.0, ge=0.0, le=10.0, description="Exponent on the visible share pixels/total_pixels.")
        truncation_factor: float = Field(
            0.8, ge=0.0, le=1.0, description="Factor for an object cut by the frame edge."
        )
        noise_std: float = Field(0.05, ge=0.0, le=1.0, description="Std of the Gaussian noise added to confidence.")
        min_pixels: int = Field(30, ge=1, description="Objects with fewer visible pixels are never reported.")
        max_distance_m: float = Field(8.0, gt=0.0, le=1000.0, description="Objects farther away are never reported.")
        report_threshold: float = Field(
            0.1, ge=0.0, le=1.0, description="Detections with a lower (noisy) confidence are not reported."
        )

    def __init__(self, params: OracleSegDetector.Params, ctx: PluginContext | None = None):
        self.params = params
        self.ctx = ctx or PluginContext()
        self.vocabulary: set[str] | None = None
        self.reset(self.ctx.seed)

    def __repr__(self) -> str:
        return f"OracleSegDetector({self.params!r})"

    def set_vocabulary(self, classes: Sequence[str]) -> None:
        self.vocabulary = set(classes) if classes else None

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng(int(seed))

    def clean_confidence(self, obj: VisibleObject, shape: tuple[int, int]) -> float:
        """The noise-free confidence of the model above, for a frame of ``shape = (H, W)``."""
        p = self.params
        h, w = shape
        if obj.pixels <= 0:
            return 0.0
        f_area = 1.0 - math.exp(-(obj.pixels / float(h * w)) / p.area_scale)
        d = max(0.0, float(obj.distance)) if math.isfinite(obj.distance) else math.inf
        f_dist = 1.0 / (1.0 + (d / p.distance_half_m) ** 2)
        total = obj.total_pixels if obj.total_pixels > 0 else obj.pixels
        f_occl: float = min(1.0, obj.pixels / total) ** p.occlusion_power
        x0, y0, x1, y1 = obj.bbox
        truncated = obj.truncated or x0 <= 0 or y0 <= 0 or x1 >= w or y1 >= h
        f_trunc = p.truncation_factor if truncated else 1.0
        return p.max_confidence * f_area * f_dist * f_occl * f_trunc

    def detect(self, frame: Frame) -> list[Detection]:
        p = self.params
        shape = frame.rgb.shape[:2] if frame.rgb is not None else frame.seg.shape[:2]
        out: list[Detection] = []
        # Draw one noise sample per object in view, found or not, so that the stream of draws
        # depends only on what is in view (not on the vocabulary).
        objects = sorted(frame.objects, key=lambda o: o.instance_id)
        noise = self.rng.normal(0.0, p.noise_std, size=len(objects)) if p.noise_std > 0 else np.zeros(len(objects))
        for obj, eps in zip(objects, noise):
            if self.vocabulary is not None and obj.label not in self.vocabulary:
                continue
            if obj.pixels < p.min_pixels or not (obj.distance <= p.max_distance_m):
                continue
            conf = float(np.clip(self.clean_confidence(obj, shape) + eps, 0.0, 1.0))
            if conf < p.report_threshold:
                continue
            x0, y0, x1, y1 = obj.bbox
            out.append(Detection(obj.label, conf, (int(x0), int(y0), int(x1), int(y1)), obj.instance_id))
        return out
