"""Run specs: the whole, strict description of a semx run.

A :class:`RunSpec` is built from parts (scene, env, reward, detector, vlm, agent, curriculum,
train, eval). Every model forbids unknown keys, every field has a description and a default, and
ranges are checked. Plugin params travel as plain mappings: the plugin validates them against its
own ``Params`` model when it is loaded, and the error then names the plugin.

Specs are YAML files: :func:`load_spec` reads one, :func:`dump_spec` writes the fully resolved
spec back, so a run folder records exactly what ran.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Literal, Mapping, Sequence, Union

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from semx.errors import Problem, SpecError, did_you_mean

SceneSelector = Union[str, list[str]]


class StrictModel(BaseModel):
    """Base of every spec model: unknown keys are errors, defaults are validated too."""

    model_config = ConfigDict(extra="forbid", validate_default=True, validate_assignment=True)


# --------------------------------------------------------------------------------------------
# Parts
# --------------------------------------------------------------------------------------------


class SceneSpec(StrictModel):
    """Which simulator and which of its scenes to train in."""

    plugin: str = Field("rooms", description="Scene plugin name (entry point in `semx.scenes`).")
    params: dict[str, Any] = Field(
        default_factory=dict, description="Params for the scene plugin, validated by the plugin."
    )
    scenes: SceneSelector = Field(
        "train",
        description="Default scene set for training: a set name (train, val, test, all), ids, "
        "a glob such as `kitchen-*`, or a comma-separated list of those.",
    )


class DomainRandomizationSpec(StrictModel):
    """Per-episode randomisation of the scene's appearance and layout details."""

    textures: bool = Field(False, description="Randomise wall/floor textures and object colours.")
    lights: bool = Field(False, description="Randomise the light direction.")
    small_objects: bool = Field(False, description="Re-place small objects on their supports.")
    furniture_jitter_m: float = Field(
        0.0, ge=0.0, le=0.5, description="Max random shift of furniture, in metres (0 = off)."
    )


class EnvSpec(StrictModel):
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
        "auto", description="`auto` uses EGL when a GPU-backed EGL is present, else TinyRenderer."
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
    domain_randomization: DomainRandomizationSpec = Field(
        default_factory=DomainRandomizationSpec, description="Domain randomisation switches."
    )

    @model_validator(mode="after")
    def _check(self) -> "EnvSpec":
        if self.state_size > self.width:
            raise ValueError(
                f"state_size ({self.state_size}) cannot exceed the frame width ({self.width})"
            )
        return self


class LayerSpec(StrictModel):
    """One reward layer: a plugin instance under a name that phase weights refer to."""

    name: str = Field(
        ..., min_length=1, pattern=r"^[A-Za-z_][A-Za-z0-9_\-]*$", description="Layer name."
    )
    plugin: str | None = Field(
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
        -1.0, le=0.0, description="R_C, the reward of a step that collided (≤ 0)."
    )
    layers: list[LayerSpec] = Field(
        default_factory=_default_layers, description="Reward layers, weighted per phase."
    )

    @model_validator(mode="after")
    def _unique(self) -> "RewardSpec":
        names = [layer.name for layer in self.layers]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"layer names must be unique; repeated: {', '.join(dupes)}")
        return self


class DetectorSpec(StrictModel):
    """The object detector."""

    plugin: str = Field("oracle-seg", description="Detector plugin (in `semx.detectors`).")
    params: dict[str, Any] = Field(default_factory=dict, description="Params for the plugin.")


class CacheSpec(StrictModel):
    """Record/replay cache of VLM answers in a SQLite file."""

    mode: Literal["off", "record", "replay"] = Field(
        "off",
        description="`record`: serve hits, call and store misses; `replay`: serve hits, a miss "
        "fails (counted); `off`: no cache.",
    )
    path: str | None = Field(
        None, description="SQLite file; default `<run>/vlm_cache.sqlite`."
    )


class VlmSpec(StrictModel):
    """The VLM backend asked on a VLM-Query action."""

    plugin: str = Field("scene-oracle", description="VLM backend plugin (in `semx.vlm_backends`).")
    params: dict[str, Any] = Field(default_factory=dict, description="Params for the plugin.")
    prompt: str | None = Field(
        None, description="Prompt sent with the image; null uses the documented default."
    )
    cache: CacheSpec = Field(default_factory=CacheSpec, description="Answer cache.")


class NoiseSpec(StrictModel):
    """Exploration noise added to the actor's output while training."""

    kind: Literal["gaussian", "ou"] = Field("gaussian", description="Gaussian or Ornstein–Uhlenbeck.")
    sigma: float = Field(0.3, ge=0.0, le=5.0, description="Initial noise scale.")
    sigma_final: float = Field(0.05, ge=0.0, le=5.0, description="Noise scale after decay.")
    decay_steps: int = Field(
        20_000, ge=0, description="Env steps over which sigma decays linearly (0 = no decay)."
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


class AgentSpec(StrictModel):
    """DDPG hyperparameters."""

    algo: Literal["ddpg"] = Field("ddpg", description="The learning algorithm.")
    actor_hidden: list[int] = Field([256, 256], min_length=1, description="Actor MLP hidden sizes.")
    critic_hidden: list[int] = Field([256, 256], min_length=1, description="Critic MLP hidden sizes.")
    actor_lr: float = Field(1e-4, gt=0.0, le=1.0, description="Actor Adam learning rate.")
    critic_lr: float = Field(1e-3, gt=0.0, le=1.0, description="Critic Adam learning rate.")
    gamma: float = Field(0.99, ge=0.0, le=1.0, description="Discount factor γ.")
    tau: float = Field(0.005, gt=0.0, le=1.0, description="Polyak factor τ for target networks.")
    batch_size: int = Field(128, ge=1, le=65536, description="Minibatch size.")
    buffer_size: int = Field(100_000, ge=1, description="Replay buffer capacity, transitions.")
    buffer_obs_dtype: Literal["float32", "float16"] = Field(
        "float32", description="How the replay buffer stores observations (float16 halves their memory)."
    )
    learning_starts: int = Field(1000, ge=0, description="Env steps before the first update.")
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

    @field_validator("actor_hidden", "critic_hidden")
    @classmethod
    def _positive(cls, v: list[int]) -> list[int]:
        if any(h < 1 for h in v):
            raise ValueError("hidden sizes must be ≥ 1")
        return v


class PhaseSpec(StrictModel):
    """One curriculum phase."""

    name: str = Field(..., min_length=1, description="Phase name (shown in tables and logs).")
    weights: dict[str, float] = Field(
        default_factory=dict, description="Weight of each reward layer; missing layers weigh 0."
    )
    steps: int = Field(..., ge=1, description="Env-step budget of the phase.")
    scenes: SceneSelector | None = Field(
        None, description="Scene set of the phase; null uses `scene.scenes`."
    )
    max_steps: int | None = Field(
        None, ge=1, description="Episode length in this phase; null uses `env.max_steps`."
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


class TrainSpec(StrictModel):
    """Run control while training."""

    checkpoint_every: int = Field(5000, ge=1, description="Write a checkpoint every N env steps.")
    keep_checkpoints: int = Field(3, ge=1, description="Periodic checkpoints kept (phase ends are kept).")
    save_buffer: bool = Field(True, description="Include the replay buffer in checkpoints.")
    log_every: int = Field(500, ge=1, description="Write scalars every N env steps.")
    tensorboard: bool = Field(True, description="Write TensorBoard event files.")


class EvalSpec(StrictModel):
    """Default evaluation protocol."""

    scenes: SceneSelector = Field("test", description="Scene set, ids or glob to evaluate on.")
    episodes: int = Field(4, ge=1, description="Episodes per scene (and per phase).")
    max_steps: int | None = Field(None, ge=1, description="Episode length; null uses `env.max_steps`.")
    seed: int = Field(1000, ge=0, description="Seed of the evaluation episodes (start poses).")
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


def _cross_field_problems(
    layer_names: Sequence[str], phases: Sequence[tuple[Any, Sequence[str]]]
) -> list[tuple[str, str]]:
    """``(path, message)`` for weights of unconfigured layers and repeated phase names."""
    problems: list[tuple[str, str]] = []
    known = set(layer_names)
    listed = ", ".join(sorted(known)) or "none"
    for i, (_, weights) in enumerate(phases):
        for key in weights:
            if key not in known:
                problems.append((
                    f"curriculum[{i}].weights.{key}",
                    f"no reward layer named {key!r}{did_you_mean(str(key), known)}; configured layers: {listed}",
                ))
    names = [name for name, _ in phases]
    dupes = sorted({str(n) for n in names if names.count(n) > 1})
    if dupes:
        problems.append(("curriculum", f"phase names must be unique; repeated: {', '.join(dupes)}"))
    return problems


def _raw_cross_field_problems(data: Mapping[str, Any]) -> list[tuple[str, str]]:
    """The cross-field checks on a raw mapping that failed field validation, best effort, so that
    a weight for a missing layer is reported together with the field errors."""
    reward = data.get("reward", {})
    layers = reward.get("layers") if isinstance(reward, Mapping) else None
    if layers is None:
        names = [layer.name for layer in _default_layers()]
    elif isinstance(layers, list):
        names = [l.get("name") for l in layers if isinstance(l, Mapping) and isinstance(l.get("name"), str)]
    else:
        return []
    curriculum = data.get("curriculum")
    if curriculum is None:
        phases = [(p.name, list(p.weights)) for p in _paper_curriculum()]
    elif isinstance(curriculum, list):
        phases = [
            (p.get("name"), list(p["weights"]) if isinstance(p.get("weights"), Mapping) else [])
            for p in curriculum if isinstance(p, Mapping)
        ]
        if len(phases) != len(curriculum):
            return []
    else:
        return []
    return _cross_field_problems(names, phases)


#: plugin params named exactly like one of these (case-insensitive) are refused: secrets come
#: from the environment only, through a param that names the variable (e.g. ``api_key_env``)
SECRET_PARAM_NAMES = frozenset({
    "api_key", "apikey", "secret", "secret_key", "client_secret", "password", "passwd",
    "token", "access_token", "auth_token", "refresh_token", "bearer", "authorization",
    "credentials", "private_key",
})


def _secret_keys(data: Any, path: str) -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = []
    if isinstance(data, Mapping):
        for k, v in data.items():
            sub = f"{path}.{k}"
            if str(k).lower() in SECRET_PARAM_NAMES:
                out.append((sub, f"a secret does not belong in a spec (it is saved with the run); put it "
                                 f"in an environment variable and name that with `{k}_env` instead"))
            out += _secret_keys(v, sub)
    elif isinstance(data, list):
        for i, v in enumerate(data):
            out += _secret_keys(v, f"{path}[{i}]")
    return out


def secret_param_problems(spec: "RunSpec") -> list[tuple[str, str]]:
    """``(path, message)`` for every plugin param named like a secret (see SECRET_PARAM_NAMES)."""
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
        pattern=r"^[A-Za-z0-9_.\-]+$",
        description="Run name; the run folder is `<output_dir>/<name>`. Null derives one from the "
        "spec file and time.",
    )
    seed: int = Field(0, ge=0, le=2**32 - 1, description="Root seed; every other seed derives from it.")
    output_dir: str = Field("runs", min_length=1, description="Folder that holds run folders.")
    scene: SceneSpec = Field(default_factory=SceneSpec, description="Scene plugin and scenes.")
    env: EnvSpec = Field(default_factory=EnvSpec, description="Environment.")
    reward: RewardSpec = Field(default_factory=RewardSpec, description="Layered reward.")
    detector: DetectorSpec = Field(default_factory=DetectorSpec, description="Object detector.")
    vlm: VlmSpec = Field(default_factory=VlmSpec, description="VLM backend.")
    agent: AgentSpec = Field(default_factory=AgentSpec, description="DDPG agent.")
    curriculum: list[PhaseSpec] = Field(
        default_factory=_paper_curriculum, min_length=1, description="Curriculum phases, in order."
    )
    train: TrainSpec = Field(default_factory=TrainSpec, description="Run control.")
    eval: EvalSpec = Field(default_factory=EvalSpec, description="Evaluation protocol.")

    @model_validator(mode="after")
    def _cross_checks(self) -> "RunSpec":
        problems = _cross_field_problems(
            [layer.name for layer in self.reward.layers],
            [(p.name, list(p.weights)) for p in self.curriculum],
        )
        problems += secret_param_problems(self)
        if problems:
            raise ValueError("\n".join(f"{_AT}{path}: {msg}" for path, msg in problems))
        return self

    # convenience -------------------------------------------------------------------------

    def phase_scenes(self, index: int) -> SceneSelector:
        return self.curriculum[index].scenes or self.scene.scenes

    def phase_max_steps(self, index: int) -> int:
        return self.curriculum[index].max_steps or self.env.max_steps

    def total_steps(self) -> int:
        return sum(p.steps for p in self.curriculum)

    def spec_hash(self) -> str:
        """A stable hash of the resolved spec (16 hex digits)."""
        text = json.dumps(self.model_dump(mode="json"), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


# --------------------------------------------------------------------------------------------
# Loading and dumping
# --------------------------------------------------------------------------------------------


_UNION_TAGS = {"str", "list[str]", "int", "float", "none"}
_AT = "@"  # prefix of a cross-field problem line: "@curriculum[1].weights.foo: message"


def _loc_to_path(loc: Sequence[Any]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def problems_from_validation(err: ValidationError, source: str, prefix: str = "") -> list[Problem]:
    """Turn a pydantic ValidationError into one :class:`Problem` per error, with field paths."""
    problems: list[Problem] = []
    for e in err.errors(include_url=False):
        # pydantic adds union-member tags ("str", "list[str]") to the loc of union errors
        loc = [p for p in e["loc"] if not (isinstance(p, str) and p in _UNION_TAGS)]
        path = _loc_to_path(loc)
        msg = e["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, ") :]
        if e["type"] == "extra_forbidden":
            msg = "unknown field"
        # a cross-field validator reports several problems, one "@path: message" per line
        for line in msg.split("\n"):
            sub = path
            if line.startswith(_AT):
                rel, line = line[len(_AT) :].split(": ", 1)
                sub = f"{path}.{rel}" if path else rel
            if prefix:
                sub = f"{prefix}.{sub}" if sub else prefix
            problems.append(Problem(source, sub, line))
    return problems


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
        for path, message in _raw_cross_field_problems(data):
            if (path, message) not in seen:
                problems.append(Problem(source, path, message))
        raise SpecError(problems) from None


def read_yaml(path: str | Path) -> Any:
    """Read a YAML file, turning I/O and syntax errors into :class:`SpecError`."""
    p = Path(path)
    if not p.exists():
        raise SpecError([Problem(str(p), "", "no such file")])
    if p.is_dir():
        raise SpecError([Problem(str(p), "", "is a folder, not a YAML file")])
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise SpecError([Problem(str(p), "", f"cannot read: {err}")]) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise SpecError([Problem(str(p), "", f"invalid YAML: {where}{problem}")]) from None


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
            value = yaml.safe_load(raw)
        except yaml.YAMLError:
            value = raw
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
    text = yaml.safe_dump(spec.model_dump(mode="json"), sort_keys=False, allow_unicode=True)
    if path is not None:
        Path(path).write_text(text, encoding="utf-8")
    return text


def json_schema() -> dict[str, Any]:
    """The JSON Schema of :class:`RunSpec`."""
    return RunSpec.model_json_schema()
