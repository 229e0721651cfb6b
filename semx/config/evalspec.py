"""The evaluation part of a run spec: the protocol whose values ``eval``'s defaults are, and the
baselines evaluated beside the agent.

Part of :mod:`semx.config.schema`, which re-exports every name here.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from semx.config.base import (
    MAX_LIST,
    MAX_NAME,
    MAX_SEED,
    PluginName,
    SceneSelector,
    StrictModel,
    assumed,
    worker_count,
)


@dataclass(frozen=True)
class Protocol:
    """The evaluation protocol semx's results and benchmarks use, stated once: the scene set,
    start poses per scene, steps per episode, the seed of the start poses, and the fewest
    training seeds a comparison of trained policies may rest on. ``eval``'s defaults are this
    protocol's (its steps come from ``env.max_steps`` unless ``eval.max_steps`` is set)."""

    scenes: str = "test"
    episodes: int = 4
    steps: int = 100
    seed: int = 1000
    min_seeds: int = 10

    def key(self) -> str:
        """A short name for the evaluation (scenes, poses, steps, seed; not ``min_seeds``): the
        records of one evaluation of a run are cached under it (``benchmarks/learning.py``)."""
        text = json.dumps({"scenes": self.scenes, "episodes": self.episodes, "steps": self.steps,
                           "seed": self.seed}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:10]


#: the protocol of docs/results.md and benchmarks/learning.py (docs/evaluation.md)
PROTOCOL = Protocol()


class BaselineSpec(StrictModel):
    """A baseline evaluated beside the agent's phases: a plugin of the `semx.baselines` group."""

    name: PluginName = Field(
        ..., description="Baseline plugin (`semx plugins list`), e.g. `random`, `frontier`.",
        **assumed("The paper compares no baselines; the default rows are `random` and `frontier`."),
    )
    label: str | None = Field(
        None, min_length=1, max_length=MAX_NAME, pattern=r"^[A-Za-z0-9_][A-Za-z0-9_\-.()=,:]*$",
        description="Its row label in tables and records; defaults to `name`. Two rows of one plugin need two labels.",
        **assumed("A row is named after its plugin unless two rows share one."),
    )
    params: dict[str, Any] = Field(
        default_factory=dict, description="Params for the plugin, checked against its `Params`.",
        **assumed("The plugin's own defaults (docs/defaults.md, Evaluation)."),
    )

    @property
    def row(self) -> str:
        return self.label or self.name


def _default_baselines() -> list[BaselineSpec]:
    return [BaselineSpec(name="random"), BaselineSpec(name="frontier")]


class EvalSpec(StrictModel):
    """Default evaluation protocol."""

    scenes: SceneSelector = Field(
        PROTOCOL.scenes, description="Scene set, ids or glob to evaluate on.",
        **assumed("The paper evaluates on held-out test scenes (30 in AI2-THOR, Table 1) without naming "
                  "them; semx's `test` set is 32 `rooms`."),
    )
    episodes: int = Field(
        PROTOCOL.episodes, ge=1, le=100_000, description="Episodes per scene (and per phase).",
        **assumed("The paper reports one number per scene; four episodes give a 95 % interval at modest cost.",
                  unit="episodes a scene"),
    )
    max_steps: int | None = Field(
        None, ge=1, le=1_000_000, description="Episode length; null uses `env.max_steps`.",
        **assumed("Evaluate at the episode length the agent was trained for.", unit="steps"),
    )
    seed: int = Field(
        PROTOCOL.seed, ge=0, le=MAX_SEED, description="Seed of the evaluation episodes (start poses).",
        **assumed("Any value away from the training seed; start poses are `derive(seed, \"eval\", scene, "
                  "episode)`, the same for every phase and baseline."),
    )
    visibility_m: float = Field(
        3.0, gt=0.0, le=100.0,
        description="Floor cells within this distance in view count as covered, metres.",
        **assumed("About the depth of a room; floor beyond it is not counted as explored.", unit="m"),
    )
    detections: Literal["every_step", "as_run"] = Field(
        "every_step",
        description="`every_step`: the evaluator runs its own detector on every step whose frame is new (a "
        "query or a blocked move repeats the frame before and counts nothing), whatever the env detected for "
        "its reward, so TDO/TCS of every phase and baseline are comparable; `as_run`: count only the detections the env "
        "made for its reward (none in a phase without a detection layer, shown as '/').",
        **assumed("The paper prints '/' for phase 1, where no detector ran; detecting on every step makes "
                  "every row comparable. `as_run` is the paper's reading."),
    )
    acting: Literal["greedy", "sampled", "both"] = Field(
        "greedy",
        description="How the agent's phases act: `greedy`, the actor's action as it is; `sampled`, plus its own "
        "exploration noise at the end of its schedule (agent.noise's kind at sigma_final), seeded by each "
        "episode's start-pose seed, in rows labelled `Phase k (name, sampled)`; `both`: a greedy and a "
        "sampled row per phase. Baselines act as they do.",
        **assumed("DDPG's policy is deterministic and the paper evaluates it so; a sampled row is its own "
                  "row, never averaged with the greedy one.", added=True),
    )
    phases: Literal["auto", "all", "last"] = Field(
        "auto",
        description="The agent's phase checkpoints evaluated: `all`, `last`, or `auto`: every phase in "
        "`semx eval` (its `--phases` overrides it), the last in a `semx ablate` trial (Table 3 reads the last).",
        **assumed("A trial's table compares cells by their final policy, so it evaluates the last phase only; "
                  "`all` serves a grid of one configuration's seeds whose tables show every phase.", added=True),
    )
    baselines: list[BaselineSpec] = Field(
        default_factory=_default_baselines, max_length=MAX_LIST,
        description="Baselines `semx eval` runs beside the agent when `--policy` names none, and the rows "
        "`--policy` may name by label.",
        **assumed("The two references every table had; `--policy` names others (a label, or a plugin with "
                  "options such as `frontier(legacy=true)`)."),
    )
    workers: int | Literal["auto"] = Field(
        "auto",
        description="Worker processes that run the evaluation episodes: 0 runs them in the evaluating "
        "process; N ≥ 1 spreads them over N processes; `auto`: one per core (at most 16), or 0 on one "
        "core, under 2000 env steps in all, or inside a worker process (an ablation trial). The records "
        "are the same either way (docs/evaluation.md).",
        **assumed("No learner to overlap with, so one worker per core keeps the cores busy; a worker's start "
                  "costs more than a small evaluation wins (measured in docs/defaults.md, Evaluation workers).",
                  unit="processes"),
    )

    @field_validator("workers", mode="before")
    @classmethod
    def _workers_count_or_auto(cls, value: Any) -> Any:
        return worker_count(value)

    @model_validator(mode="after")
    def _labels_unique(self) -> EvalSpec:
        rows = [b.row for b in self.baselines]
        twice = sorted({r for r in rows if rows.count(r) > 1})
        if twice:
            raise ValueError(f"baselines: row label {twice[0]!r} appears twice; give each a `label`")
        return self
