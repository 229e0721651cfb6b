"""The semantic (VLM) layer (eq. 4) and the penalty on consecutive queries.

On a VLM-Query step whose VLM result is present and ok, the score ``SC`` in [-1, 1] is
discretised with thresholds ``low`` and ``high`` (paper: -0.3 and +0.3)::

    level(SC) = -1  if SC <  low
                 0  if low <= SC < high
                +1  if SC >= high

and ``r_sem = level(SC) - consecutive_penalty·[previous action was a query] - query_cost``.

* A step that is not a query earns 0.
* A failed query (``vlm.ok`` False) earns no level (0) and is counted in the metrics; it still
  pays the consecutive penalty and the query cost, since the agent chose the action.
* A query without a VLM result (the query target is the detector or nothing) is scored like a
  failed query but not counted as a failure.
* A repeated view cannot earn (``repeats: no_gain``, beyond the paper): a query whose view (the
  agent's floor cell of ``view_cell_m`` and heading bin of ``view_deg``; by default the cell
  alone) was already queried this episode scores ``min(level, 0)``. A deterministic VLM
  (temperature 0, or a cache) would otherwise pay the same +1 for the same good view every time
  the agent comes back to ask, and turning on the spot to ask about each heading would pay
  more than going somewhere new.
* A cap on paid queries (``paid_per_episode``, beyond the paper): once that many queries of the
  episode have earned +1, a later query scores ``min(level, 0)``, so a policy cannot make
  asking its main income; null (the default) sets no cap.
* "Consecutive" uses ``step.previous_action`` when the host gives it, otherwise the layer's own
  memory of the last step it scored (cleared by ``reset``).
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

from pydantic import Field, model_validator

from semx.config.base import PluginParams
from semx.protocols import Action, LayerOutput, PluginContext, StepContext


def discretise(score: float, low: float = -0.3, high: float = 0.3) -> float:
    """Eq. 4: -1, 0 or +1 for a score in [-1, 1]."""
    if score < low:
        return -1.0
    if score < high:
        return 0.0
    return 1.0


class SemanticLayer:
    """Discretised VLM score on a query, minus a penalty for a query right after a query."""

    class Params(PluginParams):
        low: float = Field(-0.3, ge=-1.0, le=1.0, description="SC below this pays -1 (paper: -0.3).")
        high: float = Field(0.3, ge=-1.0, le=1.0, description="SC at or above this pays +1 (paper: +0.3).")
        consecutive_penalty: float = Field(
            0.5, ge=0.0, le=100.0,
            description="Subtracted when a query directly follows a query (paper: penalised, amount unstated).",
        )
        query_cost: float = Field(
            0.0, ge=0.0, le=100.0, description="Subtracted on every query (0: only the paper's terms)."
        )
        repeats: Literal["no_gain", "pay"] = Field(
            "no_gain",
            description="A query of a view already queried this episode: `no_gain` scores min(level, 0) "
            "(cannot be farmed); `pay` scores it like any other (the paper is silent).",
        )
        paid_per_episode: int | None = Field(
            None, ge=0, le=100_000,
            description="Queries per episode that can earn +1; a later query scores min(level, 0). "
            "null: no cap (the paper sets none).",
        )
        view_cell_m: float = Field(0.5, gt=0.0, le=10.0, description="Floor cell that identifies a view, metres.")
        view_deg: float = Field(
            360.0, gt=0.0, le=360.0,
            description="Heading bin that identifies a view, degrees (360: the cell alone, so turning on the "
            "spot and asking again is a repeat).",
        )

        @model_validator(mode="after")
        def _order(self) -> SemanticLayer.Params:
            if not self.low < self.high:
                raise ValueError(f"low ({self.low}) must be below high ({self.high})")
            return self

    requires: ClassVar[frozenset[str]] = frozenset({"vlm"})

    def __init__(self, params: SemanticLayer.Params, ctx: PluginContext | None = None):
        self.params = params
        self.reset()

    def reset(self) -> None:
        self._last: Action | None = None
        self._queries = 0
        self._failed = 0
        self._consecutive = 0
        self._paid = 0
        self._views: set[tuple[int, int, int]] = set()

    def _view(self, step: StepContext) -> tuple[int, int, int]:
        pose = step.frame.pose
        p = self.params
        yaw_bins = max(1, int(round(360.0 / p.view_deg)))
        yaw = int(round(math.degrees(pose.yaw) / p.view_deg)) % yaw_bins
        return (int(math.floor(pose.x / p.view_cell_m)), int(math.floor(pose.y / p.view_cell_m)), yaw)

    def score(self, step: StepContext) -> LayerOutput:
        prev = step.previous_action if step.previous_action is not None else self._last
        self._last = step.action
        if not step.query:
            return LayerOutput(0.0, {"query": 0.0, "failed": 0.0, "consecutive": 0.0})
        self._queries += 1
        consecutive = prev == Action.QUERY
        self._consecutive += int(consecutive)
        value = -self.params.query_cost - (self.params.consecutive_penalty if consecutive else 0.0)
        metrics = {"query": 1.0, "consecutive": float(consecutive), "failed": 0.0}
        vlm = step.vlm
        view = self._view(step)
        repeat = view in self._views
        self._views.add(view)
        metrics["repeat"] = float(repeat)
        if vlm is not None and vlm.ok and vlm.score is not None:
            level = discretise(float(vlm.score), self.params.low, self.params.high)
            if repeat and self.params.repeats == "no_gain":
                level = min(level, 0.0)
            cap = self.params.paid_per_episode
            if level > 0 and cap is not None:
                metrics["capped"] = float(self._paid >= cap)
                level = level if self._paid < cap else 0.0
                self._paid += int(level > 0)
            value += level
            metrics.update(score=float(vlm.score), level=level)
        elif vlm is not None:
            self._failed += 1
            metrics["failed"] = 1.0
        metrics.update(
            episode_queries=float(self._queries),
            episode_failed=float(self._failed),
            episode_consecutive=float(self._consecutive),
        )
        return LayerOutput(float(value), metrics)
