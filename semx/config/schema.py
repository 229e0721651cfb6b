"""The parts of a run spec: one strict model per section (scene, env, reward, detector, vlm,
agent, curriculum phase, train, eval), and the evaluation protocol whose values ``eval``'s
defaults are. :class:`~semx.config.runspec.RunSpec` puts them together.

Every model forbids unknown keys, every field has a description and a default, and ranges are
checked. Plugin params travel as plain mappings: the plugin validates them against its own
``Params`` model (a :class:`~semx.config.base.PluginParams`) when it is loaded, and the error
then names the plugin.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from semx.config.base import (
    MAX_BUFFER,
    MAX_LIST,
    MAX_NAME,
    MAX_PATH,
    MAX_SEED,
    MAX_STEPS,
    MAX_WEIGHT,
    HiddenSizes,
    PluginName,
    SceneSelector,
    StrictModel,
    Weight,
)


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
        "`discrete`: Discrete(4), for other libraries' agents (DQN, PPO) on the env; semx's DDPG "
        "cannot train it, so a spec file (validate, train) refuses it.",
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
