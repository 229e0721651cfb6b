"""The parts of a run spec: one strict model per section (scene, env, reward, detector, vlm,
agent, curriculum phase, train, eval), and the evaluation protocol whose values ``eval``'s
defaults are. :class:`~semx.config.runspec.RunSpec` puts them together. The perception parts
are here; the agent, curriculum and run control are in :mod:`semx.config.agentspec`, the
evaluation in :mod:`semx.config.evalspec` (both re-exported here).

Every model forbids unknown keys, every field has a description, a default and its source (the
place in the paper that states it, or the reason for semx's assumption: :func:`~semx.config.base.paper`,
:func:`~semx.config.base.assumed`), and ranges are checked. Plugin params travel as plain
mappings: the plugin validates them against its own ``Params`` model (a
:class:`~semx.config.base.PluginParams`) when it is loaded, and the error then names the plugin.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from semx.config.agentspec import AgentSpec, ImitationSpec, NoiseSpec, PhaseSpec, TrainSpec, _paper_curriculum
from semx.config.base import (
    MAX_LIST,
    MAX_NAME,
    MAX_PATH,
    MAX_WEIGHT,
    PluginName,
    SceneSelector,
    StrictModel,
    assumed,
    paper,
    worker_count,
)
from semx.config.evalspec import PROTOCOL, BaselineSpec, EvalSpec, Protocol, _default_baselines

__all__ = [
    "PROTOCOL", "AgentSpec", "BaselineSpec", "CacheSpec", "DetectorSpec", "DomainRandomizationSpec", "EnvSettings",
    "EnvSpec", "EvalSpec", "ImitationSpec", "LayerSpec", "NoiseSpec", "PhaseSpec", "Protocol", "RewardSpec",
    "SceneSpec", "TrainSpec", "VlmSpec", "_default_baselines", "_default_layers", "_paper_curriculum", "worker_count",
]

_PLUGIN_DEFAULTS = "The plugin's own defaults (docs/defaults.md)."


class SceneSpec(StrictModel):
    """Which simulator and which of its scenes to train in."""

    plugin: PluginName = Field(
        "rooms", description="Scene plugin name (entry point in `semx.scenes`).",
        **assumed("The paper trained in AI2-THOR (§4), whose Unity build cannot be downloaded everywhere nor "
                  "run headless on CPU-only machines; `rooms` is pybullet (docs/scenes.md)."),
    )
    params: dict[str, Any] = Field(
        default_factory=dict, description="Params for the scene plugin, validated by the plugin.",
        **assumed("The plugin's own defaults (docs/defaults.md, Scenes)."),
    )
    scenes: SceneSelector = Field(
        "train",
        description="Default scene set for training: a set name (train, val, test, all), ids, "
        "a glob such as `kitchen-*`, or a comma-separated list of those.",
        **assumed("The paper trains on a subset of AI2-THOR's 120 scenes it does not name (§4); semx fixes a "
                  "train/val/test split (docs/defaults.md, Scenes)."),
    )
    max_repaired_share: float = Field(
        0.5, ge=0.0, le=1.0,
        description="A run whose share of frames with NaN/infinite depth, or of frames without a usable "
        "segmentation (each counted on its own), is above this ends `degraded` (exit code 3), not "
        "`completed`; 1 never flags a run.",
        **assumed("A repaired frame is still usable, so the odd glitch must not fail a run; a scene that breaks "
                  "most of its frames trains on repairs. The same 0.5 as `vlm.max_failure_share` "
                  "(docs/defaults.md, Broken inputs).", unit="share of frames"),
    )


_RANDOMISATION = ("The paper randomises in one ablation (Table 3, row 4) without saying how; off by default, "
                  "`examples/ablation.yaml` turns it on.")


class DomainRandomizationSpec(StrictModel):
    """Per-episode randomisation of the scene's appearance and layout details."""

    textures: bool = Field(False, description="Randomise wall/floor textures and object colours.",
                           **assumed(_RANDOMISATION))
    lights: bool = Field(False, description="Randomise the light direction.", **assumed(_RANDOMISATION))
    small_objects: bool = Field(False, description="Re-place small objects on their supports.",
                                **assumed(_RANDOMISATION))
    furniture_jitter_m: float = Field(
        0.0, ge=0.0, le=0.5, description="Max random shift of furniture, in metres (0 = off).",
        **assumed(_RANDOMISATION + " Its 0.1 m keeps rooms passable.", unit="m"),
    )


_FRAME = paper("§3.2: the 480x640 depth frame", unit="px")


class EnvSpec(StrictModel):
    """The exploration environment: camera, motion, episode and state vector."""

    width: int = Field(640, ge=16, le=4096, description="Frame width in pixels.", **_FRAME)
    height: int = Field(480, ge=12, le=4096, description="Frame height in pixels.", **_FRAME)
    fov_deg: float = Field(
        90.0, gt=10.0, lt=170.0, description="Vertical field of view, degrees.",
        **assumed("AI2-THOR's default field of view, where the paper trained.", unit="°"),
    )
    camera_height_m: float = Field(
        1.5, gt=0.1, le=3.0, description="Camera height above floor, metres.",
        **assumed("About the height of AI2-THOR's agent camera.", unit="m"),
    )
    step_size_m: float = Field(
        0.25, gt=0.0, le=2.0, description="MoveForward distance, metres.",
        **assumed("AI2-THOR's default grid size; the paper's PL values are multiples of 0.25.", unit="m"),
    )
    rotation_deg: float = Field(
        30.0, gt=0.0, le=180.0, description="RotateLeft/Right angle, degrees.",
        **assumed("A common AI2-THOR rotation step; 12 turns make a full circle.", unit="°"),
    )
    max_steps: int = Field(
        200, ge=1, le=1_000_000, description="Episode length (truncation), steps.",
        **assumed("Not stated; long enough to cross a room several times at 0.25 m a step.", unit="steps"),
    )
    state_size: int = Field(
        128, ge=1, le=4096, description="Length N of the depth state vector (paper: 128; 37, 73).",
        **paper("§3.2: the 128-dimensional depth state vector", "37 and 73 in the ablation (Table 3).",
                unit="values"),
    )
    depth_max_m: float = Field(
        5.0, gt=0.1, le=100.0, description="Depth that maps to 1.0 in the state vector, metres.",
        **assumed("Rooms are a few metres a side; deeper readings saturate at 1.0.", unit="m"),
    )
    state_reduction: Literal["band", "obstacles"] = Field(
        "band",
        description="How the depth frame becomes the state vector: `band`, the nearest depth per "
        "column bin over rows H/4–3H/4; `obstacles`, the nearest return per column bin over the "
        "whole frame among points 0.05–2.0 m above the floor (floor and ceiling left out).",
        **assumed("The paper says only \"spatially downsample\". `band` is semx's first reading and "
                  "loses low furniture up close (docs/state.md); `obstacles` reads it down to the "
                  "frame's bottom edge.", added=True),
    )
    action_space: Literal["continuous", "discrete"] = Field(
        "continuous",
        description="`continuous`: Box(-1,1,(4,)) whose argmax is the action (DDPG); "
        "`discrete`: Discrete(4), for other libraries' agents (DQN, PPO) on the env; semx's DDPG "
        "cannot train it, so a spec file (validate, train) refuses it.",
        **paper("§3.2: DDPG's continuous output converted to four discrete actions",
                "`discrete` is there for DQN/PPO-style libraries."),
    )
    renderer: Literal["auto", "tiny", "egl"] = Field(
        "auto", description="`auto`: EGL on a GPU; software EGL (Mesa llvmpipe) from 320x240; else "
        "TinyRenderer (docs/scenes.md, Rendering). `tiny` and `egl` force one.",
        **assumed("A rule, not a timing, so one spec gives one run on every machine with the same renderers; "
                  "the rule's measurements are in docs/defaults.md, Renderer."),
    )
    query_target: Literal["vlm", "detector", "none"] = Field(
        "vlm",
        description="What the fourth action calls: the VLM backend, the detector (the paper's "
        "ablation, counted as TDC), or nothing.",
        **paper("§3.1.3: the VLM-Query action", "`detector` is Table 3's \"detector calls replacing "
                "VLM-Query\"; `none` makes the fourth action a no-op."),
    )
    detector_runs: Literal["every_step", "on_query"] = Field(
        "every_step", description="Run the detector on every step, or only on a query action.",
        **assumed("The paper's object layer rewards new classes as they come into view, which needs detections "
                  "on every step; `on_query` is the cheaper ablation."),
    )
    terminate_on_collision: bool = Field(
        False, description="End the episode (terminated=True) on the first collision.",
        **assumed("The paper penalises a collision (R_C, eq. 1) and does not say it ends the episode; a blocked "
                  "move leaves the agent in place."),
    )
    observe_last_action: bool = Field(
        False,
        description="Append the last action (one-hot, 4 values) and whether it collided (1 value) "
        "to the depth state vector, so the state shows what the consecutive-query penalty and a "
        "blocked move depend on (the paper's state is the depth vector alone).",
        **assumed("Off keeps the paper's state (§3.2). The quickstart turns it on: a query or a blocked move "
                  "does not change the depth, so a memoryless policy loops on them (docs/state.md)."),
    )
    observe_map: bool = Field(
        False,
        description="Append 17 values from the agent's own map of the episode (built from its depth "
        "frames and odometry, never ground truth): per 45° sector around the heading, unexplored "
        "frontier and the nearest remembered obstacle, plus visits to the current cell "
        "(docs/state.md; beyond the paper).",
        **assumed("Off keeps the paper's state (§3.2). On, it raised the quickstart's coverage on the val "
                  "scenes (measured in docs/training.md)."),
    )
    mask_query: bool = Field(
        False,
        description="Make the fourth action (VLM-Query) unavailable in a phase where no weighted layer reads "
        "what a query returns (phases 1-2 of the curriculum): a continuous action's argmax is taken over the "
        "first three values; the env's action_masks() says so for maskable learners (docs/training.md).",
        **assumed("Off keeps the paper's four actions in every phase (§3.2); there a query in phases 1-2 "
                  "costs a step and earns nothing.", added=True),
    )
    observe_loop: bool = Field(
        False,
        description="Append 3 values that let a policy leave a loop: steps since the last move that "
        "went anywhere, repeats of the last action, and visits to the current cell this episode, "
        "each log(1 + k) / log(1 + max_steps) (docs/state.md; beyond the paper).",
        **assumed("Off keeps the paper's state (§3.2). The own map's visit count stops at 5, so turning on "
                  "the spot or querying again becomes a fixed point of a greedy policy.", added=True),
    )
    observe_grid: bool = Field(
        False,
        description="Append the agent's own map as an egocentric image: seen floor and obstacles on a "
        "16 × 16 square of 0.5 m cells centred on the agent and turned with it (512 values), built from its "
        "depth frames and odometry, never ground truth (docs/state.md; beyond the paper).",
        **assumed("Off keeps the paper's state (§3.2). The 17 map values summarise the map by sector; the "
                  "planners that beat the learners plan on the whole map, so this hands a learner the map "
                  "itself (8 m across: the 3 m coverage radius each way and some beyond).", added=True),
    )
    observe_advice: Literal["frontier", "nbv"] | None = Field(
        None,
        description="Append a classical planner's next action on the agent's own map, one-hot over "
        "RotateLeft, MoveForward, RotateRight (3 values): `frontier` (the repaired frontier explorer) or "
        "`nbv` (next-best-view), built as the evaluator builds the baseline and told each executed action; "
        "the policy may follow or leave it (docs/state.md; beyond the paper).",
        **assumed("Off keeps the paper's state (§3.2). On, the learner starts from what a planner would do "
                  "and can learn where to do otherwise (a query, an object); it reads no ground truth.",
                  added=True),
    )
    domain_randomization: DomainRandomizationSpec = Field(
        default_factory=DomainRandomizationSpec, description="Domain randomisation switches."
    )

    @model_validator(mode="after")
    def _check(self) -> EnvSpec:
        if self.state_size > self.width:
            raise ValueError(
                f"state_size ({self.state_size}) cannot exceed the frame width ({self.width})"
            )
        return self


#: the name :class:`EnvSpec` had first, kept importable
EnvSettings = EnvSpec


class LayerSpec(StrictModel):
    """One reward layer: a plugin instance under a name that phase weights refer to."""

    name: str = Field(
        ..., min_length=1, max_length=MAX_NAME, pattern=r"^[A-Za-z_][A-Za-z0-9_\-]*$", description="Layer name.",
        **paper("§3.1, eq. 2: the geometric, object and semantic layers", "The default layers' names."),
    )
    plugin: PluginName | None = Field(
        None, description="Reward-layer plugin (in `semx.reward_layers`); defaults to `name`.",
        **assumed("A layer named like its plugin needs no `plugin`; two instances of one plugin need two names."),
    )
    params: dict[str, Any] = Field(
        default_factory=dict, description="Params for the plugin.",
        **assumed("The plugin's own defaults (docs/defaults.md, Reward layers)."),
    )

    @property
    def plugin_name(self) -> str:
        return self.plugin or self.name


def _default_layers() -> list[LayerSpec]:
    return [LayerSpec(name="geometric"), LayerSpec(name="objects"), LayerSpec(name="semantic")]


class RewardSpec(StrictModel):
    """The layered reward: `R_C` on a collision, otherwise the weighted sum of the layers."""

    collision_penalty: float = Field(
        -1.0, ge=-MAX_WEIGHT, le=0.0, description="R_C, the reward of a step that collided (≤ 0).",
        **assumed("The paper has R_C (eq. 1) but no value. −1 is equal and opposite to the most a step earns "
                  "from the normalised geometric term and to one semantic level, without dwarfing the object term."),
    )
    layers: list[LayerSpec] = Field(
        default_factory=_default_layers, max_length=MAX_LIST, description="Reward layers, weighted per phase.",
        **paper("§3.1, eq. 2: geometric, object and semantic layers"),
    )

    @model_validator(mode="after")
    def _unique(self) -> RewardSpec:
        names = [layer.name for layer in self.layers]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"layer names must be unique; repeated: {', '.join(dupes)}")
        return self


class DetectorSpec(StrictModel):
    """The object detector."""

    plugin: PluginName = Field(
        "oracle-seg", description="Detector plugin (in `semx.detectors`).",
        **assumed("The paper uses YOLO-World (§3.1.2), a download and a GPU; the oracle reads the simulator's "
                  "segmentation with detector-like confidences (docs/rewards.md)."),
    )
    params: dict[str, Any] = Field(default_factory=dict, description="Params for the plugin.",
                                   **assumed(_PLUGIN_DEFAULTS))


class CacheSpec(StrictModel):
    """Record/replay cache of VLM answers in a SQLite file."""

    mode: Literal["off", "record", "replay"] = Field(
        "off",
        description="`record`: serve hits, call and store misses; `replay`: serve hits, a miss "
        "fails (counted); `off`: no cache.",
        **assumed("Caching is opt-in; `record` for paid runs."),
    )
    path: str | None = Field(
        None, min_length=1, max_length=MAX_PATH, description="SQLite file; default `<run>/vlm_cache.sqlite`.",
        **assumed("In the run folder, so a run's answers stay with it."),
    )


class VlmSpec(StrictModel):
    """The VLM backend asked on a VLM-Query action."""

    plugin: PluginName = Field(
        "scene-oracle", description="VLM backend plugin (in `semx.vlm_backends`).",
        **assumed("The paper uses GPT-4o (§3.1.3); the oracle runs offline on CPU. `openai` is GPT-4o."),
    )
    params: dict[str, Any] = Field(default_factory=dict, description="Params for the plugin.",
                                   **assumed(_PLUGIN_DEFAULTS))
    prompt: str | None = Field(
        None, max_length=100_000, description="Prompt sent with the image; null uses the documented default.",
        **assumed("The paper's \"specific semantic prompt\" (§3.1.3) is not given; semx's `DEFAULT_PROMPT` asks "
                  "how desirable it is to explore the facing direction, for a reply that can be range-checked "
                  "(docs/vlm.md)."),
    )
    cache: CacheSpec = Field(default_factory=CacheSpec, description="Answer cache.")
    max_failure_share: float = Field(
        0.5, ge=0.0, le=1.0,
        description="A run whose share of failed VLM queries (any error; queries the budget refused "
        "were not asked and are not counted) is above this ends `degraded` (exit code 3), not "
        "`completed`; 1 never flags a run.",
        **assumed("The paper has no failure rule. Above half, the semantic phase mostly learned from zeros; a "
                  "down server fails every query, a healthy one far fewer (docs/defaults.md, Broken inputs).",
                  unit="share of queries"),
    )
