"""The ablation's "acc" term: reward the detector's confidence in what it newly detects.

The paper names an "Accuracy Reward" that "considers the detection accuracy of objects" but gives
no formula; semx defines it as a confidence-weighted form of eq. 3. With ``c_k`` the highest
confidence of class ``k`` among this step's detections (at or above ``min_confidence``) and
``best_k`` the highest confidence of ``k`` earlier in the episode (0 if never seen):

* ``mode: new`` (default): ``r_acc = sum of the n_max largest c_k over classes k not seen
  before`` — each new class pays its confidence instead of 1, so ``0 <= r_acc <= r_obj``.
* ``mode: improvement``: ``r_acc = sum of the n_max largest max(0, c_k - best_k)`` over all
  classes in view — a first sighting pays ``c_k``, a later, clearer view pays the gain. Over an
  episode a class pays at most its best confidence, so the term cannot be farmed.

Steps without detections earn 0.
"""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field

from semx.config.base import PluginParams
from semx.protocols import LayerOutput, PluginContext, StepContext


class AccuracyLayer:
    """Confidence of new detections (see the module docstring for the formula)."""

    class Params(PluginParams):
        mode: Literal["new", "improvement"] = Field(
            "new",
            description="`new`: sum of confidences of classes new this episode; `improvement`: "
            "sum of gains over each class's best confidence so far.",
        )
        n_max: int = Field(3, ge=1, le=1000, description="At most this many classes pay per step.")
        min_confidence: float = Field(
            0.25, ge=0.0, le=1.0, description="Detections below this confidence are ignored."
        )

    requires: ClassVar[frozenset[str]] = frozenset({"detections"})

    def __init__(self, params: AccuracyLayer.Params, ctx: PluginContext | None = None):
        self.params = params
        self.best: dict[str, float] = {}

    def reset(self) -> None:
        self.best = {}

    def score(self, step: StepContext) -> LayerOutput:
        if step.detections is None:
            return LayerOutput(0.0, {"paid_classes": 0.0})
        conf: dict[str, float] = {}
        for d in step.detections:
            if d.confidence >= self.params.min_confidence:
                conf[d.label] = max(conf.get(d.label, 0.0), float(d.confidence))
        if self.params.mode == "new":
            gains = [c for k, c in conf.items() if k not in self.best]
        else:
            gains = [c - self.best.get(k, 0.0) for k, c in conf.items()]
            gains = [g for g in gains if g > 0.0]
        for k, c in conf.items():
            self.best[k] = max(self.best.get(k, 0.0), c)
        paid = sorted(gains, reverse=True)[: self.params.n_max]
        mean_conf = sum(conf.values()) / len(conf) if conf else 0.0
        return LayerOutput(float(sum(paid)), {"paid_classes": float(len(paid)), "mean_confidence": mean_conf})
