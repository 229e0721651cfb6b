"""The object-detection layer (eq. 3): ``r_obj = min(N_new, N_max)``.

With ``count: classes`` (the paper), ``N_new`` counts the distinct classes among this step's
detections (at or above ``min_confidence``) that are not yet in the episode's memory of detected
classes; they are then added to the memory. With ``count: instances`` (beyond the paper) the
memory holds object instances (``Detection.instance_id``; a detection without one counts by its
class), so the second chair in a room is news too: one turn in place fills a class memory, an
instance memory only fills by going to where the objects are. Steps without detections
(``step.detections is None``: no detector ran) earn 0 and leave the memory as it is.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

from pydantic import Field

from semx.config.base import PluginParams
from semx.protocols import LayerOutput, PluginContext, StepContext


class ObjectsLayer:
    """``r_obj = min(N_new, n_max)`` against the episode's memory of classes (or instances)."""

    class Params(PluginParams):
        n_max: int = Field(3, ge=1, le=1000, description="N_max: cap on new objects rewarded in one step.")
        count: Literal["classes", "instances"] = Field(
            "classes",
            description="What is new: an object class not yet detected this episode (the paper), or "
            "an object instance (beyond the paper: rewards going to see more objects).",
        )
        min_confidence: float = Field(
            0.25, ge=0.0, le=1.0, description="Detections below this confidence are ignored."
        )

    requires: ClassVar[frozenset[str]] = frozenset({"detections"})

    def __init__(self, params: ObjectsLayer.Params, ctx: PluginContext | None = None):
        self.params = params
        self.seen: set[Any] = set()

    def reset(self) -> None:
        self.seen = set()

    def _key(self, d: Any) -> Any:
        if self.params.count == "classes":
            return d.label
        return d.instance_id if d.instance_id >= 0 else ("label", d.label)

    def score(self, step: StepContext) -> LayerOutput:
        if step.detections is None:
            return LayerOutput(0.0, {f"new_{self.params.count}": 0.0, f"seen_{self.params.count}": float(len(self.seen))})
        keys = {self._key(d) for d in step.detections if d.confidence >= self.params.min_confidence}
        new = keys - self.seen
        self.seen |= new
        return LayerOutput(
            float(min(len(new), self.params.n_max)),
            {
                f"new_{self.params.count}": float(len(new)),
                f"seen_{self.params.count}": float(len(self.seen)),
                "detections": float(len(step.detections)),
            },
        )
