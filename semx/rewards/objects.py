"""The object-detection layer (eq. 3): ``r_obj = min(N_new_classes, N_max)``.

``N_new_classes`` counts the distinct classes among this step's detections (at or above
``min_confidence``) that are not yet in the episode's memory of detected classes; they are then
added to the memory. Steps without detections (``step.detections is None``: no detector ran)
earn 0 and leave the memory as it is.
"""

from __future__ import annotations

from typing import ClassVar

from pydantic import BaseModel, ConfigDict, Field

from semx.protocols import LayerOutput, PluginContext, StepContext


class ObjectsLayer:
    """``r_obj = min(N_new_classes, n_max)`` against the episode's memory of classes."""

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")

        n_max: int = Field(3, ge=1, le=1000, description="N_max: cap on new classes rewarded in one step.")
        min_confidence: float = Field(
            0.25, ge=0.0, le=1.0, description="Detections below this confidence are ignored."
        )

    requires: ClassVar[frozenset[str]] = frozenset({"detections"})

    def __init__(self, params: "ObjectsLayer.Params", ctx: PluginContext | None = None):
        self.params = params
        self.seen: set[str] = set()

    def reset(self) -> None:
        self.seen = set()

    def score(self, step: StepContext) -> LayerOutput:
        if step.detections is None:
            return LayerOutput(0.0, {"new_classes": 0.0, "seen_classes": float(len(self.seen))})
        labels = {d.label for d in step.detections if d.confidence >= self.params.min_confidence}
        new = labels - self.seen
        self.seen |= new
        return LayerOutput(
            float(min(len(new), self.params.n_max)),
            {
                "new_classes": float(len(new)),
                "seen_classes": float(len(self.seen)),
                "detections": float(len(step.detections)),
            },
        )
