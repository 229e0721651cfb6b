"""``constant``: a VLM backend that always answers the same score. Useful as a control run."""

from __future__ import annotations

from typing import ClassVar

from pydantic import Field

from semx.protocols import PluginContext, PluginParams, VlmRequest, VlmResult


class ConstantParams(PluginParams):
    score: float = Field(0.0, ge=-1.0, le=1.0, description="The score every query returns.")


class ConstantBackend:
    Params = ConstantParams
    backend_name: ClassVar[str] = "constant"

    def __init__(self, params: ConstantParams, ctx: PluginContext):
        self.params = params
        self.model = f"constant-{params.score:+.2f}"
        self._queries = 0

    def reset(self, seed: int) -> None:
        pass

    def query(self, request: VlmRequest) -> VlmResult:
        self._queries += 1
        return VlmResult(ok=True, score=self.params.score, reason="constant")

    def stats(self) -> dict[str, float]:
        return {"queries": float(self._queries), "failures": 0.0}
