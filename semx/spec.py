"""Run specs: the whole, strict description of a semx run.

A :class:`RunSpec` is built from parts (scene, env, reward, detector, vlm, agent, curriculum,
train, eval). Every model forbids unknown keys, every field has a description and a default, and
ranges are checked. Plugin params travel as plain mappings: the plugin validates them against its
own ``Params`` model when it is loaded, and the error then names the plugin.

Specs are YAML files: :func:`load_spec` reads one, :func:`dump_spec` writes the fully resolved
spec back, so a run folder records exactly what ran.
"""

from __future__ import annotations

import errno
import hashlib
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, Mapping, Sequence, Union

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from semx.errors import Problem, SpecError, did_you_mean

#: upper bounds of fields that have no natural one: far above any real run, low enough that a
#: value that passes cannot crash training by size alone
MAX_STEPS = 1_000_000_000  # env steps of a phase, decay and warm-up lengths, intervals
MAX_BUFFER = 10_000_000  # replay-buffer transitions
MAX_HIDDEN = 4096  # units of one hidden layer
MAX_HIDDEN_LAYERS = 16
MAX_SEED = 2**32 - 1
MAX_NAME = 100  # phase, layer and run names
MAX_PLUGIN_NAME = 200
MAX_PATH = 4096
MAX_WEIGHT = 1000.0  # |phase weight| and |R_C|
MAX_LIST = 1000  # phases, layers, scene-selector items

Name = Annotated[str, Field(min_length=1, max_length=MAX_NAME)]
PluginName = Annotated[str, Field(min_length=1, max_length=MAX_PLUGIN_NAME)]
Selector = Annotated[str, Field(max_length=10_000)]
SceneSelector = Union[Selector, Annotated[list[Selector], Field(max_length=MAX_LIST)]]
Weight = Annotated[float, Field(ge=-MAX_WEIGHT, le=MAX_WEIGHT)]
HiddenSizes = Annotated[list[Annotated[int, Field(ge=1, le=MAX_HIDDEN)]],
                        Field(min_length=1, max_length=MAX_HIDDEN_LAYERS)]


class StrictModel(BaseModel):
    """Base of every spec model: unknown keys are errors, defaults are validated too.

    Numbers are strict: a boolean is not a number, a string is never converted to one, an int
    field refuses 64.0 (a float field takes 64), and NaN and infinities are refused.
    """

    model_config = ConfigDict(extra="forbid", validate_default=True, validate_assignment=True,
                              strict=True, allow_inf_nan=False)


# --------------------------------------------------------------------------------------------
# Parts
# --------------------------------------------------------------------------------------------


class SceneSpec(StrictModel):
    """Which simulator and which of its scenes to train in."""

    plugin: PluginName = Field("rooms", description="Scene plugin name (entry point in `semx.scenes`).")
    params: dict[str, Any] = Field(
        default_factory=dict, description="Params for the scene plugin, validated by the plugin."
    )
    scenes: SceneSelector = Field(
        "train",
        description="Default scene set for training: a set name (train, val, test, all), ids, "
        "a glob such as `kitchen-*`, or a comma-separated list of those.",
    )
    max_repaired_share: float = Field(
        0.5, ge=0.0, le=1.0,
        description="A run whose share of frames with NaN/infinite depth, or of frames without a usable "
        "segmentation (each counted on its own), is above this ends `degraded` (exit code 3), not "
        "`completed`; 1 never flags a run.",
    )


class DomainRandomizationSpec(StrictModel):
    """Per-episode randomisation of the scene's appearance and layout details."""

    textures: bool = Field(False, description="Randomise wall/floor textures and object colours.")
    lights: bool = Field(False, description="Randomise the light direction.")
    small_objects: bool = Field(False, description="Re-place small objects on their supports.")
    furniture_jitter_m: float = Field(
        0.0, ge=0.0, le=0.5, description="Max random shift of furniture, in metres (0 = off)."
    )


class EnvSettings(StrictModel):
    """The exploration environment: camera, motion, episode and state vector."""

    width: int = Field(640, ge=16, le=4096, description="Frame width in pixels.")
    height: int = Field(480, ge=12, le=4096, description="Frame height in pixels.")
    fov_deg: float = Field(90.0, gt=10.0, lt=170.0, description="Vertical field of view, degrees.")
    camera_height_m: float = Field(1.5, gt=0.1, le=3.0, description="Camera height above floor, metres.")
    step_size_m: float = Field(0.25, gt=0.0, le=2.0, description="MoveForward distance, metres.")
    rotation_deg: float = Field(30.0, gt=0.0, le=180.0, description="RotateLeft/Right angle, degrees.")
    max_steps: int = Field(200, ge=1, le=1_000_000, description="Episode length (truncation), steps.")
    state_size: int = Field(
        128, ge=1, le=4096, description="Length N of the depth state vector (paper: 128; 37, 73)."
    )
    depth_max_m: float = Field(
        5.0, gt=0.1, le=100.0, description="Depth that maps to 1.0 in the state vector, metres."
    )
    action_space: Literal["continuous", "discrete"] = Field(
        "continuous",
        description="`continuous`: Box(-1,1,(4,)) whose argmax is the action (DDPG); "
        "`discrete`: Discrete(4).",
    )
    renderer: Literal["auto", "tiny", "egl"] = Field(
        "auto", description="`auto`: EGL on a GPU; software EGL (Mesa llvmpipe) from 320x240; else "
        "TinyRenderer (docs/scenes.md, Rendering). `tiny` and `egl` force one."
    )
    query_target: Literal["vlm", "detector", "none"] = Field(
        "vlm",
        description="What the fourth action calls: the VLM backend, the detector (the paper's "
        "ablation, counted as TDC), or nothing.",
    )
    detector_runs: Literal["every_step", "on_query"] = Field(
        "every_step", description="Run the detector on every step, or only on a query action."
    )
    terminate_on_collision: bool = Field(
        False, description="End the episode (terminated=True) on the first collision."
    )
    observe_last_action: bool = Field(
        False,
        description="Append the last action (one-hot, 4 values) and whether it collided (1 value) "
        "to the depth state vector, so the state shows what the consecutive-query penalty and a "
        "blocked move depend on (the paper's state is the depth vector alone).",
    )
    observe_map: bool = Field(
        False,
        description="Append 17 values from the agent's own map of the episode (built from its depth "
        "frames and odometry, never ground truth): per 45° sector around the heading, unexplored "
        "frontier and the nearest remembered obstacle, plus visits to the current cell "
        "(docs/state.md; beyond the paper).",
    )
    domain_randomization: DomainRandomizationSpec = Field(
        default_factory=DomainRandomizationSpec, description="Domain randomisation switches."
    )

    @model_validator(mode="after")
    def _check(self) -> EnvSettings:
        if self.state_size > self.width:
            raise ValueError(
                f"state_size ({self.state_size}) cannot exceed the frame width ({self.width})"
            )
        return self


class LayerSpec(StrictModel):
    """One reward layer: a plugin instance under a name that phase weights refer to."""

    name: str = Field(
        ..., min_length=1, max_length=MAX_NAME, pattern=r"^[A-Za-z_][A-Za-z0-9_\-]*$", description="Layer name."
    )
    plugin: PluginName | None = Field(
        None, description="Reward-layer plugin (in `semx.reward_layers`); defaults to `name`."
    )
    params: dict[str, Any] = Field(default_factory=dict, description="Params for the plugin.")

    @property
    def plugin_name(self) -> str:
        return self.plugin or self.name


def _default_layers() -> list[LayerSpec]:
    return [LayerSpec(name="geometric"), LayerSpec(name="objects"), LayerSpec(name="semantic")]


class RewardSpec(StrictModel):
    """The layered reward: `R_C` on a collision, otherwise the weighted sum of the layers."""

    collision_penalty: float = Field(
        -1.0, ge=-MAX_WEIGHT, le=0.0, description="R_C, the reward of a step that collided (≤ 0)."
    )
    layers: list[LayerSpec] = Field(
        default_factory=_default_layers, max_length=MAX_LIST, description="Reward layers, weighted per phase."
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

    plugin: PluginName = Field("oracle-seg", description="Detector plugin (in `semx.detectors`).")
    params: dict[str, Any] = Field(default_factory=dict, description="Params for the plugin.")


class CacheSpec(StrictModel):
    """Record/replay cache of VLM answers in a SQLite file."""

    mode: Literal["off", "record", "replay"] = Field(
        "off",
        description="`record`: serve hits, call and store misses; `replay`: serve hits, a miss "
        "fails (counted); `off`: no cache.",
    )
    path: str | None = Field(
        None, min_length=1, max_length=MAX_PATH, description="SQLite file; default `<run>/vlm_cache.sqlite`."
    )


class VlmSpec(StrictModel):
    """The VLM backend asked on a VLM-Query action."""

    plugin: PluginName = Field("scene-oracle", description="VLM backend plugin (in `semx.vlm_backends`).")
    params: dict[str, Any] = Field(default_factory=dict, description="Params for the plugin.")
    prompt: str | None = Field(
        None, max_length=100_000, description="Prompt sent with the image; null uses the documented default."
    )
    cache: CacheSpec = Field(default_factory=CacheSpec, description="Answer cache.")
    max_failure_share: float = Field(
        0.5, ge=0.0, le=1.0,
        description="A run whose share of failed VLM queries (any error; queries the budget refused "
        "were not asked and are not counted) is above this ends `degraded` (exit code 3), not "
        "`completed`; 1 never flags a run.",
    )


class NoiseSpec(StrictModel):
    """Exploration noise added to the actor's output while training."""

    kind: Literal["gaussian", "ou"] = Field("gaussian", description="Gaussian or Ornstein–Uhlenbeck.")
    sigma: float = Field(0.3, ge=0.0, le=5.0, description="Initial noise scale.")
    sigma_final: float = Field(0.05, ge=0.0, le=5.0, description="Noise scale after decay.")
    decay_steps: int = Field(
        20_000, ge=0, le=MAX_STEPS, description="Env steps over which sigma decays linearly (0 = no decay)."
    )
    theta: float = Field(0.15, gt=0.0, le=10.0, description="OU mean reversion rate.")
    epsilon: float = Field(
        0.2, ge=0.0, le=1.0,
        description="Probability of a uniformly random action instead of the actor's noisy one "
        "(after `learning_starts`); added noise cannot change the argmax of a saturated actor, this can.",
    )
    epsilon_final: float = Field(
        0.05, ge=0.0, le=1.0, description="Random-action probability after `decay_steps` (linear decay)."
    )
    schedule: Literal["run", "phase"] = Field(
        "run",
        description="`run`: sigma and epsilon decay over the run's env steps; `phase`: the decay "
        "restarts at every curriculum phase, so a later phase explores its new reward too.",
    )


class AgentSpec(StrictModel):
    """DDPG hyperparameters."""

    algo: Literal["ddpg"] = Field("ddpg", description="The learning algorithm.")
    actor_hidden: HiddenSizes = Field([256, 256], description="Actor MLP hidden sizes.")
    critic_hidden: HiddenSizes = Field([256, 256], description="Critic MLP hidden sizes.")
    actor_lr: float = Field(1e-4, gt=0.0, le=1.0, description="Actor Adam learning rate.")
    critic_lr: float = Field(1e-3, gt=0.0, le=1.0, description="Critic Adam learning rate.")
    gamma: float = Field(0.99, ge=0.0, le=1.0, description="Discount factor γ.")
    tau: float = Field(0.005, gt=0.0, le=1.0, description="Polyak factor τ for target networks.")
    batch_size: int = Field(128, ge=1, le=65536, description="Minibatch size.")
    buffer_size: int = Field(100_000, ge=1, le=MAX_BUFFER, description="Replay buffer capacity, transitions.")
    buffer_obs_dtype: Literal["float32", "float16"] = Field(
        "float32", description="How the replay buffer stores observations (float16 halves their memory)."
    )
    learning_starts: int = Field(1000, ge=0, le=MAX_STEPS, description="Env steps before the first update.")
    action_l2: float = Field(
        0.0, ge=0.0, le=10.0,
        description="Actor-loss penalty on the mean square of the actor's pre-tanh output; keeps "
        "the tanh out of saturation (0 = plain DDPG; the example specs use 0.01).",
    )
    updates_per_step: float = Field(
        1.0, gt=0.0, le=64.0, description="Gradient updates per env step (fractions allowed)."
    )
    critic_action: Literal["continuous", "onehot"] = Field(
        "continuous",
        description="What the critic sees of an action: the continuous 4-vector (the paper's "
        "DDPG), or the one-hot of its argmax, the action actually executed (actor trained "
        "through a straight-through softmax).",
    )
    actor_gradient: Literal["straight_through", "all_actions"] = Field(
        "straight_through",
        description="With `critic_action: onehot`: train the actor through a straight-through "
        "softmax of the taken action, or on the expected Q of all four actions under that softmax "
        "(`all_actions`, needs `critic_action: onehot`).",
    )
    noise: NoiseSpec = Field(default_factory=NoiseSpec, description="Exploration noise.")
    relabel: Literal["relabel", "keep", "clear"] = Field(
        "relabel",
        description="At a phase change: re-weight stored raw reward terms with the new weights "
        "(`relabel`), keep old sums (`keep`), or empty the buffer (`clear`).",
    )
    device: Literal["cpu", "cuda", "auto"] = Field("cpu", description="Torch device.")
    torch_threads: int | None = Field(
        None, ge=1, le=256, description="torch.set_num_threads; null leaves torch's default."
    )

    @model_validator(mode="after")
    def _actor_gradient_needs_onehot(self) -> AgentSpec:
        if self.actor_gradient == "all_actions" and self.critic_action != "onehot":
            raise ValueError("actor_gradient 'all_actions' needs critic_action 'onehot' (the critic must "
                             "score each discrete action)")
        return self


class PhaseSpec(StrictModel):
    """One curriculum phase."""

    name: str = Field(..., min_length=1, max_length=MAX_NAME, description="Phase name (shown in tables and logs).")
    weights: dict[Annotated[str, Field(max_length=MAX_NAME)], Weight] = Field(
        default_factory=dict, description="Weight of each reward layer; missing layers weigh 0."
    )
    steps: int = Field(..., ge=1, le=MAX_STEPS, description="Env-step budget of the phase.")
    scenes: SceneSelector | None = Field(
        None, description="Scene set of the phase; null uses `scene.scenes`."
    )
    max_steps: int | None = Field(
        None, ge=1, le=1_000_000, description="Episode length in this phase; null uses `env.max_steps`."
    )
    collision_penalty: float | None = Field(
        None, ge=-MAX_WEIGHT, le=0.0,
        description="R_C in this phase; null uses `reward.collision_penalty`.",
    )


def _paper_curriculum() -> list[PhaseSpec]:
    return [
        PhaseSpec(name="geometric", weights={"geometric": 1.0}, steps=50_000),
        PhaseSpec(name="object-aware", weights={"geometric": 0.25, "objects": 0.75}, steps=50_000),
        PhaseSpec(
            name="semantic",
            weights={"geometric": 0.25, "objects": 0.75, "semantic": 2.0},
            steps=50_000,
        ),
    ]


def worker_count(value: Any) -> Any:
    """A worker-count field's value: a whole number from 0 to 64, or ``"auto"``."""
    if value == "auto" or (isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= 64):
        return value
    raise ValueError(f"must be a whole number from 0 to 64 or 'auto', not {value!r}")


class TrainSpec(StrictModel):
    """Run control while training."""

    checkpoint_every: int = Field(5000, ge=1, le=MAX_STEPS, description="Write a checkpoint every N env steps.")
    keep_checkpoints: int = Field(3, ge=1, le=1000, description="Periodic checkpoints kept (phase ends are kept).")
    save_buffer: bool = Field(True, description="Include the replay buffer in checkpoints.")
    log_every: int = Field(500, ge=1, le=MAX_STEPS, description="Write scalars every N env steps.")
    tensorboard: bool = Field(True, description="Write TensorBoard event files.")
    env_workers: int | Literal["auto"] = Field(
        0,
        description="Env worker processes that step while the learner updates: 0 steps the env "
        "in the training process (no overlap); N ≥ 1 overlaps env steps with updates, acting with "
        "a policy N env steps' updates old; `auto`: one per core and two more, at most 16 (docs/training.md).",
    )


    @field_validator("env_workers", mode="before")
    @classmethod
    def _workers_count_or_auto(cls, value: Any) -> Any:
        return worker_count(value)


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


#: the protocol of docs/results.md and benchmarks/learning.py (docs/evaluation.md)
PROTOCOL = Protocol()


class BaselineSpec(StrictModel):
    """A baseline evaluated beside the agent's phases: a plugin of the `semx.baselines` group."""

    name: PluginName = Field(..., description="Baseline plugin (`semx plugins list`), e.g. `random`, `frontier`.")
    label: str | None = Field(
        None, min_length=1, max_length=MAX_NAME, pattern=r"^[A-Za-z0-9_][A-Za-z0-9_\-.()=,:]*$",
        description="Its row label in tables and records; defaults to `name`. Two rows of one plugin need two labels.",
    )
    params: dict[str, Any] = Field(default_factory=dict, description="Params for the plugin, checked against its `Params`.")

    @property
    def row(self) -> str:
        return self.label or self.name


def _default_baselines() -> list[BaselineSpec]:
    return [BaselineSpec(name="random"), BaselineSpec(name="frontier")]


class EvalSpec(StrictModel):
    """Default evaluation protocol."""

    scenes: SceneSelector = Field(PROTOCOL.scenes, description="Scene set, ids or glob to evaluate on.")
    episodes: int = Field(PROTOCOL.episodes, ge=1, le=100_000, description="Episodes per scene (and per phase).")
    max_steps: int | None = Field(None, ge=1, le=1_000_000, description="Episode length; null uses `env.max_steps`.")
    seed: int = Field(PROTOCOL.seed, ge=0, le=MAX_SEED, description="Seed of the evaluation episodes (start poses).")
    visibility_m: float = Field(
        3.0, gt=0.0, le=100.0,
        description="Floor cells within this distance in view count as covered, metres.",
    )
    detections: Literal["every_step", "as_run"] = Field(
        "every_step",
        description="`every_step`: the evaluator runs the detector on every step, so TDO/TCS of "
        "every phase and baseline are comparable; `as_run`: count only the detections the env "
        "made for its reward (none in a phase without a detection layer, shown as '/').",
    )
    baselines: list[BaselineSpec] = Field(
        default_factory=_default_baselines, max_length=MAX_LIST,
        description="Baselines `semx eval` runs beside the agent when `--policy` names none, and the rows "
        "`--policy` may name by label.",
    )
    workers: int | Literal["auto"] = Field(
        "auto",
        description="Worker processes that run the evaluation episodes: 0 runs them in the evaluating "
        "process; N ≥ 1 spreads them over N processes; `auto`: one per core (at most 16), or 0 on one "
        "core, under 2000 env steps in all, or inside a worker process (an ablation trial). The records "
        "are the same either way (docs/evaluation.md).",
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


@dataclass(frozen=True)
class FieldProblem:
    """One problem of a spec at its field path (relative to the model that found it)."""

    path: str
    message: str


class CrossFieldError(ValueError):
    """Every cross-field problem a model validator found, each with its field path.

    pydantic keeps the exception in the error's context, and :func:`problems_from_validation`
    reads the problems from it as they are: nothing travels as text.
    """

    def __init__(self, problems: Sequence[FieldProblem]):
        self.problems = list(problems)
        super().__init__("; ".join(f"{p.path}: {p.message}" for p in self.problems))


def cross_field_problems(data: Mapping[str, Any]) -> list[FieldProblem]:
    """Weights of unconfigured layers and repeated phase names, in a spec's JSON-shaped mapping.

    The one implementation of these checks: the RunSpec validator runs it on its own dump, and
    :func:`spec_from_mapping` on the raw mapping when field validation failed (so that a weight
    for a missing layer is reported together with the field errors). What is malformed in a raw
    mapping is skipped: field validation reports it.
    """
    reward = data.get("reward", {})
    layers = reward.get("layers") if isinstance(reward, Mapping) else None
    if layers is None:
        names = [layer.name for layer in _default_layers()]
    elif isinstance(layers, list):
        names = [str(e["name"]) for e in layers if isinstance(e, Mapping) and isinstance(e.get("name"), str)]
    else:
        return []
    curriculum = data.get("curriculum")
    if curriculum is None:
        phases = [(p.name, list(p.weights)) for p in _paper_curriculum()]
    elif isinstance(curriculum, list):
        phases = [
            (str(p.get("name")), list(p["weights"]) if isinstance(p.get("weights"), Mapping) else [])
            for p in curriculum if isinstance(p, Mapping)
        ]
        if len(phases) != len(curriculum):
            return []
    else:
        return []
    problems: list[FieldProblem] = []
    known = set(names)
    listed = ", ".join(sorted(known)) or "none"
    for i, (_, weights) in enumerate(phases):
        for key in weights:
            if key not in known:
                problems.append(FieldProblem(
                    f"curriculum[{i}].weights.{key}",
                    f"no reward layer named {key!r}{did_you_mean(str(key), known)}; configured layers: {listed}",
                ))
    phase_names = [name for name, _ in phases]
    dupes = sorted({str(n) for n in phase_names if phase_names.count(n) > 1})
    if dupes:
        problems.append(FieldProblem("curriculum", f"phase names must be unique; repeated: {', '.join(dupes)}"))
    return problems


#: plugin params named exactly like one of these (case-insensitive) are refused: secrets come
#: from the environment only, through a param that names the variable (e.g. ``api_key_env``)
SECRET_PARAM_NAMES = frozenset({
    "api_key", "apikey", "secret", "secret_key", "client_secret", "password", "passwd",
    "token", "access_token", "auth_token", "refresh_token", "bearer", "authorization",
    "credentials", "private_key",
})


def _secret_keys(data: Any, path: str) -> list[FieldProblem]:
    out: list[FieldProblem] = []
    if isinstance(data, Mapping):
        for k, v in data.items():
            sub = f"{path}.{k}"
            if str(k).lower() in SECRET_PARAM_NAMES:
                out.append(FieldProblem(sub, f"a secret does not belong in a spec (it is saved with the run); put "
                                             f"it in an environment variable and name that with `{k}_env` instead"))
            out += _secret_keys(v, sub)
    elif isinstance(data, list):
        for i, v in enumerate(data):
            out += _secret_keys(v, f"{path}[{i}]")
    return out


def secret_param_problems(spec: RunSpec) -> list[FieldProblem]:
    """Every plugin param named like a secret (see SECRET_PARAM_NAMES), at its field path."""
    found = _secret_keys(spec.scene.params, "scene.params")
    found += _secret_keys(spec.detector.params, "detector.params")
    found += _secret_keys(spec.vlm.params, "vlm.params")
    for i, layer in enumerate(spec.reward.layers):
        found += _secret_keys(layer.params, f"reward.layers[{i}].params")
    return found


class RunSpec(StrictModel):
    """The whole description of a run."""

    name: str | None = Field(
        None,
        max_length=MAX_NAME,
        pattern=r"^[A-Za-z0-9_.\-]+$",
        description="Run name; the run folder is `<output_dir>/<name>`. Null derives one from the "
        "spec file and time.",
    )
    seed: int = Field(0, ge=0, le=MAX_SEED, description="Root seed; every other seed derives from it.")
    output_dir: str = Field("runs", min_length=1, max_length=MAX_PATH, description="Folder that holds run folders.")
    scene: SceneSpec = Field(default_factory=SceneSpec, description="Scene plugin and scenes.")
    env: EnvSettings = Field(default_factory=EnvSettings, description="Environment.")
    reward: RewardSpec = Field(default_factory=RewardSpec, description="Layered reward.")
    detector: DetectorSpec = Field(default_factory=DetectorSpec, description="Object detector.")
    vlm: VlmSpec = Field(default_factory=VlmSpec, description="VLM backend.")
    agent: AgentSpec = Field(default_factory=AgentSpec, description="DDPG agent.")
    curriculum: list[PhaseSpec] = Field(
        default_factory=_paper_curriculum, min_length=1, max_length=MAX_LIST,
        description="Curriculum phases, in order."
    )
    train: TrainSpec = Field(default_factory=TrainSpec, description="Run control.")
    eval: EvalSpec = Field(default_factory=EvalSpec, description="Evaluation protocol.")

    @model_validator(mode="after")
    def _cross_checks(self) -> RunSpec:
        problems = cross_field_problems(self.model_dump(include={"reward", "curriculum"})) + secret_param_problems(self)
        if problems:
            raise CrossFieldError(problems)
        return self

    # convenience -------------------------------------------------------------------------

    def phase_scenes(self, index: int) -> SceneSelector:
        return self.curriculum[index].scenes or self.scene.scenes

    def phase_max_steps(self, index: int) -> int:
        return self.curriculum[index].max_steps or self.env.max_steps

    def phase_collision_penalty(self, index: int) -> float:
        p = self.curriculum[index].collision_penalty
        return self.reward.collision_penalty if p is None else p

    def total_steps(self) -> int:
        return sum(p.steps for p in self.curriculum)

    def spec_hash(self) -> str:
        """A stable hash of the resolved spec (16 hex digits)."""
        text = json.dumps(self.model_dump(mode="json"), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


# --------------------------------------------------------------------------------------------
# Loading and dumping
# --------------------------------------------------------------------------------------------


_UNION_TAGS = {"str", "list[str]", "int", "float", "none", "constrained-str", "list[constrained-str]"}


def _loc_to_path(loc: Sequence[Any]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


#: what a type error expected, in words
_EXPECTED = {
    "int_type": "an integer", "float_type": "a number", "bool_type": "true or false",
    "string_type": "a string", "list_type": "a list", "dict_type": "a mapping", "model_type": "a mapping",
    "model_attributes_type": "a mapping",
}


def _input_words(value: Any) -> str:
    if isinstance(value, bool):
        return f"a boolean ({str(value).lower()})"
    if value is None:
        return "null"
    if isinstance(value, str):
        from semx.errors import shorten

        return f"the string {shorten(repr(value), 60)}"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, list):
        return "a list"
    if isinstance(value, Mapping):
        return "a mapping"
    return type(value).__name__


def _type_message(expected: Sequence[str], value: Any) -> str:
    msg = f"expected {' or '.join(expected)}, not {_input_words(value)}"
    if isinstance(value, bool) and any(e in ("an integer", "a number") for e in expected):
        msg += "; true and false are not numbers"
    elif isinstance(value, float) and expected == ["an integer"] and value.is_integer():
        msg += f" (write {int(value)})"
    elif isinstance(value, str) and any(e in ("an integer", "a number", "true or false") for e in expected):
        msg += "; remove the quotes if you mean the value"
    return msg


def problems_from_validation(err: ValidationError, source: str, prefix: str = "") -> list[Problem]:
    """Turn a pydantic ValidationError into one :class:`Problem` per error, with field paths.

    Type errors say what was expected and what was given (``expected an integer, not a boolean
    (true)``); the members of a union that all refuse a value's type make one line.
    """
    problems: list[Problem] = []
    unions: dict[str, tuple[int, list[str]]] = {}  # path -> (index in problems, expected types)
    for e in err.errors(include_url=False):
        # pydantic adds union-member tags ("str", "list[str]") to the loc of union errors
        loc = [p for p in e["loc"] if not (isinstance(p, str) and p in _UNION_TAGS)]
        in_union = len(loc) != len(e["loc"])
        path = _loc_to_path(loc)
        if prefix:
            path = f"{prefix}.{path}" if path else prefix
        msg = e["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, ") :]
        if e["type"] == "extra_forbidden":
            msg = "unknown field"
        elif e["type"] == "finite_number":
            msg = "NaN and infinities are not allowed here"
        elif e["type"] in _EXPECTED:
            expected = _EXPECTED[e["type"]]
            if in_union and path in unions:  # another member of the same union: one line for both
                index, words = unions[path]
                if expected not in words:
                    words.append(expected)
                problems[index] = Problem(source, path, _type_message(words, e.get("input")))
                continue
            msg = _type_message([expected], e.get("input"))
            if in_union:
                unions[path] = (len(problems), [expected])
        cross = (e.get("ctx") or {}).get("error")
        if isinstance(cross, CrossFieldError):  # several problems, each at its own path
            problems += [Problem(source, f"{path}.{p.path}" if path else p.path, p.message) for p in cross.problems]
            continue
        problems += [Problem(source, path, line) for line in msg.split("\n")]
    # a union member that got inside the value (a list with one bad item, or too many) says
    # more than the member that refused its type: drop the latter
    drop = {index for path, (index, _) in unions.items()
            if any(i != index and (p.path == path or p.path.startswith((path + "[", path + ".")))
                   for i, p in enumerate(problems))}
    return [p for i, p in enumerate(problems) if i not in drop]


def spec_from_mapping(data: Any, source: str = "<spec>") -> RunSpec:
    """Validate a mapping as a :class:`RunSpec`; raise :class:`SpecError` listing every problem."""
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise SpecError([Problem(source, "", f"a spec must be a mapping, not {type(data).__name__}")])
    try:
        return RunSpec.model_validate(dict(data))
    except ValidationError as err:
        problems = problems_from_validation(err, source)
        seen = {(p.path, p.message) for p in problems}
        for p in cross_field_problems(data):
            if (p.path, p.message) not in seen:
                problems.append(Problem(source, p.path, p.message))
        raise SpecError(problems) from None


# --------------------------------------------------------------------------------------------
# Reading YAML: a safe, bounded loader that builds plain JSON values only
# --------------------------------------------------------------------------------------------

#: a spec file larger than this is refused before it is parsed
MAX_SPEC_BYTES = 1 << 20
#: mappings and lists nested deeper than this (counting what aliases bring in) are refused
MAX_SPEC_DEPTH = 32
#: values in a spec after expanding aliases; more is refused (an alias bomb stops here)
MAX_SPEC_VALUES = 20_000
#: a number written with more characters than this is refused (Python's int limit is 4300 digits)
MAX_NUMBER_CHARS = 40

_TAG = "tag:yaml.org,2002:"
# YAML 1.2 floats without a dot or a signed exponent (1e-4, 2E5), which PyYAML's 1.1 rules
# read as strings; a strict float field would then refuse a value that looks right
_EXP_FLOAT = re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$")


class _SpecResolver(yaml.resolver.Resolver):
    """PyYAML's resolver, plus YAML 1.2 exponent floats."""


_SpecResolver.add_implicit_resolver(_TAG + "float", _EXP_FLOAT, list("-+0123456789"))


class _SpecDumper(yaml.SafeDumper):
    """Quotes every string that :func:`parse_yaml` would read as another type."""


_SpecDumper.add_implicit_resolver(_TAG + "float", _EXP_FLOAT, list("-+0123456789"))

try:  # libyaml's parser is ~20x faster; the resolver and constructor stay in Python
    from yaml.cyaml import CParser as _CParser  # type: ignore[attr-defined]

    class _SpecLoader(_CParser, yaml.constructor.SafeConstructor, _SpecResolver):
        def __init__(self, stream: str):
            _CParser.__init__(self, stream)
            yaml.constructor.SafeConstructor.__init__(self)
            _SpecResolver.__init__(self)
except ImportError:  # pragma: no cover - PyYAML built without libyaml
    class _SpecLoader(yaml.reader.Reader, yaml.scanner.Scanner, yaml.parser.Parser,  # type: ignore[no-redef]
                      yaml.constructor.SafeConstructor, _SpecResolver):
        def __init__(self, stream: str):
            yaml.reader.Reader.__init__(self, stream)
            yaml.scanner.Scanner.__init__(self)
            yaml.parser.Parser.__init__(self)
            yaml.constructor.SafeConstructor.__init__(self)
            _SpecResolver.__init__(self)


class YamlRefused(Exception):
    """A YAML construct a spec may not hold; ``path`` is the field it was found at."""

    def __init__(self, path: str, message: str, line: int | None = None):
        self.path, self.line = path, line
        super().__init__(f"{message} (line {line})" if line else message)


def _join(path: str, key: Any) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


class _Frame:
    __slots__ = ("anchor", "height", "key", "key_lines", "path", "start_values", "value")

    def __init__(self, value: Any, path: str, anchor: str | None, start_values: int):
        self.value, self.path, self.anchor = value, path, anchor
        self.key: str | None = None  # a mapping's key waiting for its value
        self.key_lines: dict[str, int] = {}
        self.height = 1
        self.start_values = start_values


def _line(event: Any) -> int | None:
    mark = getattr(event, "start_mark", None)
    return mark.line + 1 if mark is not None else None


class _Builder:
    """Builds plain values from the parser's events, without recursion, checking as it goes:
    no explicit tags, only JSON types, no duplicate keys, bounded depth, values and numbers,
    and aliases counted at their expanded size (never expanded into new objects)."""

    def __init__(self, loader: Any):
        self.loader = loader
        self.stack: list[_Frame] = []
        self.anchors: dict[str, tuple[Any, int, int]] = {}  # name -> (value, values, height)
        self.open_anchors: set[str] = set()
        self.values = 0
        self.documents = 0
        self.root: Any = None

    # where the parser is: the path of the value being read
    def here(self) -> str:
        if not self.stack:
            return ""
        top = self.stack[-1]
        if isinstance(top.value, list):
            return _join(top.path, len(top.value))
        return _join(top.path, top.key) if top.key is not None else top.path

    def run(self) -> Any:
        ev_types = yaml.events
        while self.loader.check_event():
            ev = self.loader.get_event()
            if isinstance(ev, ev_types.ScalarEvent):
                self.scalar(ev)
            elif isinstance(ev, (ev_types.MappingStartEvent, ev_types.SequenceStartEvent)):
                self.start(ev, {} if isinstance(ev, ev_types.MappingStartEvent) else [])
            elif isinstance(ev, (ev_types.MappingEndEvent, ev_types.SequenceEndEvent)):
                self.end()
            elif isinstance(ev, ev_types.AliasEvent):
                self.alias(ev)
            elif isinstance(ev, ev_types.DocumentStartEvent):
                self.documents += 1
                if self.documents > 1:
                    raise YamlRefused("", "a spec file holds one YAML document; found a second `---`", _line(ev))
        return self.root

    def count(self, n: int, event: Any) -> None:
        self.values += n
        if self.values > MAX_SPEC_VALUES:
            raise YamlRefused(self.here(), f"more than {MAX_SPEC_VALUES} values (aliases counted at their "
                                           "expanded size); a spec is far smaller", _line(event))

    def no_tag(self, event: Any) -> None:
        tag = getattr(event, "tag", None)
        if tag is not None:
            shown = "!!" + tag[len(_TAG):] if tag.startswith(_TAG) else tag
            raise YamlRefused(self.here(), f"explicit YAML tags ({_shorten(shown, 40)}) are not allowed; "
                                           "write the plain value", _line(event))

    def waiting_for_key(self) -> bool:
        return bool(self.stack) and isinstance(self.stack[-1].value, dict) and self.stack[-1].key is None

    def scalar(self, ev: Any) -> None:
        self.no_tag(ev)
        if self.waiting_for_key():
            self.key(ev)
            return
        self.count(1, ev)
        tag = self.loader.resolve(yaml.ScalarNode, ev.value, ev.implicit)
        kind = tag[len(_TAG):] if tag.startswith(_TAG) else tag
        node = yaml.ScalarNode(tag, ev.value, ev.start_mark, ev.end_mark, ev.style)
        if kind in ("int", "float") and len(ev.value) > MAX_NUMBER_CHARS:
            raise YamlRefused(self.here(), f"a number of {len(ev.value)} characters is not accepted "
                                           f"(at most {MAX_NUMBER_CHARS})", _line(ev))
        if kind in ("int", "float"):
            digits = ev.value.lstrip("+-").replace("_", "")
            if ":" in ev.value:  # YAML 1.1 base 60: `1:30` is 90
                raise YamlRefused(self.here(), f"{_shorten(ev.value, 40)!r} reads as a YAML 1.1 base-60 number; "
                                               "write the number, or quote it to make it a string", _line(ev))
            if kind == "int" and len(digits) > 1 and digits[0] == "0" and digits[1].isdigit():
                raise YamlRefused(self.here(), f"{_shorten(ev.value, 40)!r} is octal in YAML 1.1 and decimal in "
                                               "YAML 1.2; write it without the leading zero", _line(ev))
        if kind == "null":
            value: Any = None
        elif kind == "bool":
            value = self.loader.construct_yaml_bool(node)
        elif kind in ("int", "float"):
            try:
                value = (self.loader.construct_yaml_int if kind == "int" else self.loader.construct_yaml_float)(node)
            except (ValueError, OverflowError):  # `0x_`: the resolver's pattern, not a number
                raise YamlRefused(self.here(), f"{_shorten(ev.value, 40)!r} is not a valid number", _line(ev)) from None
            if value != value:
                raise YamlRefused(self.here(), "NaN is never a valid value", _line(ev))
        elif kind == "timestamp":
            raise YamlRefused(self.here(), f"{_shorten(ev.value, 40)!r} reads as a YAML date/time, which a "
                                           "spec cannot hold; quote it to make it a string", _line(ev))
        else:  # str, and PyYAML's "value" tag for a lone `=`
            value = ev.value
        if ev.anchor is not None:
            self.anchors[ev.anchor] = (value, 1, 0)
        self.add(value, 0, ev)

    def key(self, ev: Any) -> None:
        top = self.stack[-1]
        tag = self.loader.resolve(yaml.ScalarNode, ev.value, ev.implicit)
        if tag == _TAG + "merge":
            raise YamlRefused(top.path, "merge keys (<<) are not supported; write the keys out", _line(ev))
        key = ev.value  # keys are strings, as in JSON: `on:` and `1:` are the keys "on" and "1"
        line = _line(ev) or 0
        if key in top.key_lines:
            raise YamlRefused(_join(top.path, key), f"duplicate key {_shorten(key, 60)!r} on lines "
                                                     f"{top.key_lines[key]} and {line}; a key may appear once")
        top.key_lines[key] = line
        top.key = key

    def start(self, ev: Any, value: Any) -> None:
        self.no_tag(ev)
        if self.waiting_for_key():
            raise YamlRefused(self.stack[-1].path, "a key must be a plain string, not a list or mapping", _line(ev))
        self.count(1, ev)
        if len(self.stack) + 1 > MAX_SPEC_DEPTH:
            raise YamlRefused(self.here(), f"nested deeper than {MAX_SPEC_DEPTH} levels", _line(ev))
        anchor = getattr(ev, "anchor", None)
        frame = _Frame(value, self.here(), anchor, self.values - 1)
        if anchor is not None:
            self.open_anchors.add(anchor)
        self.stack.append(frame)

    def end(self) -> None:
        frame = self.stack.pop()
        if frame.anchor is not None:
            self.open_anchors.discard(frame.anchor)
            self.anchors[frame.anchor] = (frame.value, self.values - frame.start_values, frame.height)
        self.add(frame.value, frame.height, None)

    def alias(self, ev: Any) -> None:
        name = ev.anchor
        if self.waiting_for_key():
            raise YamlRefused(self.stack[-1].path, "a key must be a plain string, not an alias", _line(ev))
        if name in self.open_anchors:
            raise YamlRefused(self.here(), f"alias *{_shorten(name, 40)} refers to the value that holds it "
                                           "(a self-referencing alias)", _line(ev))
        if name not in self.anchors:
            raise YamlRefused(self.here(), f"alias *{_shorten(name, 40)} has no anchor &{_shorten(name, 40)} "
                                           "before it", _line(ev))
        value, values, height = self.anchors[name]
        self.count(values, ev)
        if len(self.stack) + height > MAX_SPEC_DEPTH:
            raise YamlRefused(self.here(), f"nested deeper than {MAX_SPEC_DEPTH} levels (through alias "
                                           f"*{_shorten(name, 40)})", _line(ev))
        self.add(value, height, ev)

    def add(self, value: Any, height: int, ev: Any) -> None:
        if not self.stack:
            self.root = value
            return
        top = self.stack[-1]
        top.height = max(top.height, height + 1)
        if isinstance(top.value, list):
            top.value.append(value)
        else:
            top.value[top.key] = value
            top.key = None


def parse_yaml(text: str) -> Any:
    """Plain values (dict, list, str, int, float, bool, None) from YAML text.

    Raises :class:`YamlRefused` (with the field path) for what a spec may not hold, and
    ``yaml.YAMLError`` for a syntax error.
    """
    loader = _SpecLoader(text)
    builder = _Builder(loader)
    try:
        return builder.run()
    except yaml.MarkedYAMLError as err:
        err.semx_path = builder.here()  # type: ignore[attr-defined]
        raise
    finally:
        loader.dispose()


def _shorten(text: str, limit: int) -> str:
    from semx.errors import shorten

    return shorten(text, limit)


def _os_message(err: OSError) -> str:
    if err.errno == errno.ENAMETOOLONG:
        return "file name too long"
    return err.strerror or type(err).__name__


def read_yaml(path: str | Path) -> Any:
    """Read a YAML spec file with :func:`parse_yaml`; every failure is a :class:`SpecError`
    naming the file (and the field where one is known)."""
    p = Path(path)
    src = str(p)
    try:
        if not p.exists():
            raise SpecError([Problem(src, "", "no such file")])
        if p.is_dir():
            raise SpecError([Problem(src, "", "is a folder, not a YAML file")])
        with open(p, "rb") as fh:
            raw = fh.read(MAX_SPEC_BYTES + 1)
    except OSError as err:
        raise SpecError([Problem(src, "", f"cannot read: {_os_message(err)}")]) from None
    if len(raw) > MAX_SPEC_BYTES:
        raise SpecError([Problem(src, "", f"larger than {MAX_SPEC_BYTES // 1024} KiB; a spec is a few kB")])
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise SpecError([Problem(src, "", f"cannot read: not UTF-8 text (byte {err.start})")]) from None
    return parse_text(text, src)


def parse_text(text: str, source: str) -> Any:
    """:func:`parse_yaml` with its failures as a :class:`SpecError` naming ``source``."""
    try:
        return parse_yaml(text)
    except YamlRefused as err:
        raise SpecError([Problem(source, err.path, str(err))]) from None
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = err.problem or str(err).splitlines()[0]
        if "maximum nesting depth" in problem:  # libyaml's own limit (1000), met while reading ahead
            problem = f"nested deeper than {MAX_SPEC_DEPTH} levels"
        raise SpecError([Problem(source, getattr(err, "semx_path", ""), f"invalid YAML: {where}{problem}")]) from None
    except yaml.YAMLError as err:  # the reader: a character YAML does not allow
        position = getattr(err, "position", None)
        what = f"character {position + 1}: " if isinstance(position, int) else ""
        reason = getattr(err, "reason", None) or str(err).splitlines()[0]
        raise SpecError([Problem(source, "", f"invalid YAML: {what}{reason}")]) from None


def quickstart_path() -> Path:
    """The quickstart spec shipped inside the package (``semx train`` with no spec trains it)."""
    from importlib import resources

    return Path(str(resources.files("semx") / "examples" / "quickstart.yaml"))


def load_spec(path: str | Path, overrides: Sequence[str] = ()) -> RunSpec:
    """Load and validate a YAML run spec, applying ``key.path=value`` overrides first."""
    data = read_yaml(path)
    if data is not None and not isinstance(data, Mapping):
        raise SpecError([Problem(str(path), "", "a spec must be a YAML mapping at the top level")])
    data = dict(data or {})
    if overrides:
        # override the file laid over the defaults, so that a default list (the curriculum) or
        # part (agent.noise) can be reached by its path
        data = apply_overrides(_deep_merge(RunSpec().model_dump(mode="json"), data), overrides, str(path))
    return spec_from_mapping(data, source=str(path))


def _deep_merge(base: dict[str, Any], top: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in top.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict) and key != "params":
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def apply_overrides(data: dict[str, Any], overrides: Sequence[str], source: str) -> dict[str, Any]:
    """Apply ``a.b.c=value`` overrides (value parsed as YAML) to a nested mapping."""
    problems: list[Problem] = []
    for item in overrides:
        if "=" not in item:
            problems.append(Problem("--set", item, "expected KEY.PATH=VALUE"))
            continue
        key, raw = item.split("=", 1)
        try:
            value = parse_yaml(raw)
        except yaml.YAMLError:
            value = raw
        except YamlRefused as err:
            problems.append(Problem("--set", key, str(err)))
            continue
        parts = key.strip().split(".")
        node: Any = data
        for part in parts[:-1]:
            if isinstance(node, list) and part.isdigit() and int(part) < len(node):
                node = node[int(part)]
                continue
            if not isinstance(node, dict):
                problems.append(Problem("--set", key, f"{part!r} is not a mapping"))
                break
            node = node.setdefault(part, {})
        else:
            last = parts[-1]
            if isinstance(node, list) and last.isdigit() and int(last) < len(node):
                node[int(last)] = value
            elif isinstance(node, dict):
                node[last] = value
            else:
                problems.append(Problem("--set", key, f"{last!r} cannot be set"))
    if problems:
        raise SpecError(problems)
    return data


def dump_spec(spec: RunSpec, path: str | Path | None = None) -> str:
    """The fully resolved spec as YAML; written to ``path`` when given."""
    text = yaml.dump(spec.model_dump(mode="json"), Dumper=_SpecDumper, sort_keys=False, allow_unicode=True)
    if path is not None:
        Path(path).write_text(text, encoding="utf-8")
    return text


def json_schema() -> dict[str, Any]:
    """The JSON Schema of :class:`RunSpec`."""
    return RunSpec.model_json_schema()
