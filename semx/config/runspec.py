"""The run spec: :class:`RunSpec` puts the parts of :mod:`semx.config.schema` together, with
the rules that span them: layer weights name configured layers, phase names are unique, no
plugin param holds a secret, and (for a spec semx is to run) no combination of settings that
semx's trainer cannot run.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any, Mapping

from pydantic import Field, ValidationInfo, model_validator

from semx.config.base import (
    MAX_LIST,
    MAX_NAME,
    MAX_PATH,
    MAX_SEED,
    CrossFieldError,
    FieldProblem,
    SceneSelector,
    StrictModel,
    assumed,
    hash_view,
    paper,
)
from semx.config.schema import (
    AgentSpec,
    DetectorSpec,
    EnvSpec,
    EvalSpec,
    PhaseSpec,
    RewardSpec,
    SceneSpec,
    TrainSpec,
    VlmSpec,
    _default_layers,
    _paper_curriculum,
)
from semx.errors import did_you_mean

#: the validation context key that asks for the checks of a spec semx is to run
#: (:func:`run_problems`); :func:`semx.config.loading.load_spec` sets it
RUN_CONTEXT = "semx_run"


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


def run_problems(spec: RunSpec) -> list[FieldProblem]:
    """Settings that are valid one by one and together describe an env, but that semx's trainer
    cannot run: each at the field to change.

    The env itself runs them (a ``discrete`` action space is there for DQN- or PPO-style
    libraries, built with ``semx.make`` or ``ExploreEnv``), so only a spec semx is to run is
    held to these: :func:`~semx.config.loading.load_spec` (``semx validate``, ``semx train``,
    ``--resume``, ``semx eval``) and the cells of an ablation grid.
    """
    problems: list[FieldProblem] = []
    if spec.env.action_space == "discrete":
        problems.append(FieldProblem(
            "env.action_space",
            f"'discrete' cannot be trained by agent.algo '{spec.agent.algo}', which acts through the "
            "continuous 4-vector; use 'continuous' (its argmax is the action)",
        ))
    workers = spec.train.env_workers
    if spec.agent.n_step > 1 and (workers == "auto" or int(workers) > 1):
        problems.append(FieldProblem(
            "agent.n_step",
            f"n-step returns ({spec.agent.n_step}) sum the rewards of consecutive transitions of one "
            f"episode, which {workers} env workers interleave in the buffer; use train.env_workers 0 or "
            "1, or n_step 1",
        ))
    if spec.agent.algo in ("ppo", "maskable-ppo") and (workers == "auto" or int(workers) > 1):
        problems.append(FieldProblem(
            "agent.algo",
            f"{spec.agent.algo} learns from rollouts of consecutive steps of one episode, which {workers} env "
            "workers interleave; use train.env_workers 0 or 1",
        ))
    if spec.agent.imitation is not None and (workers == "auto" or int(workers) > 0):
        problems.append(FieldProblem(
            "agent.imitation",
            f"the imitation steps the training process's own env beside its teacher, which {workers} env "
            "workers would hold elsewhere; use train.env_workers 0, or imitation null",
        ))
    return problems


class RunSpec(StrictModel):
    """The whole description of a run."""

    name: str | None = Field(
        None,
        max_length=MAX_NAME,
        pattern=r"^[A-Za-z0-9_.\-]+$",
        description="Run name; the run folder is `<output_dir>/<name>`. Null derives one from the "
        "spec file and time.",
        **assumed("A name from the spec file and the time, so two runs never share a folder."),
    )
    seed: int = Field(0, ge=0, le=MAX_SEED, description="Root seed; every other seed derives from it.",
                      **assumed("Any fixed value; every other seed derives from it."))
    output_dir: str = Field("runs", min_length=1, max_length=MAX_PATH, description="Folder that holds run folders.",
                            **assumed("`runs/`, which git ignores, holds every training output."))
    scene: SceneSpec = Field(default_factory=SceneSpec, description="Scene plugin and scenes.")
    env: EnvSpec = Field(default_factory=EnvSpec, description="Environment.")
    reward: RewardSpec = Field(default_factory=RewardSpec, description="Layered reward.")
    detector: DetectorSpec = Field(default_factory=DetectorSpec, description="Object detector.")
    vlm: VlmSpec = Field(default_factory=VlmSpec, description="VLM backend.")
    agent: AgentSpec = Field(default_factory=AgentSpec, description="DDPG agent.")
    curriculum: list[PhaseSpec] = Field(
        default_factory=_paper_curriculum, min_length=1, max_length=MAX_LIST,
        description="Curriculum phases, in order.",
        **paper("§3.3 and Table 2: three phases and their weights",
                "Their 50 000 steps each are an assumption (`curriculum[].steps`)."),
    )
    train: TrainSpec = Field(default_factory=TrainSpec, description="Run control.")
    eval: EvalSpec = Field(default_factory=EvalSpec, description="Evaluation protocol.")

    @model_validator(mode="after")
    def _cross_checks(self) -> RunSpec:
        problems = cross_field_problems(self.model_dump(include={"reward", "curriculum"})) + secret_param_problems(self)
        if problems:
            raise CrossFieldError(problems)
        return self

    @model_validator(mode="after")
    def _runnable(self, info: ValidationInfo) -> RunSpec:
        context = info.context if isinstance(info.context, Mapping) else {}
        if context.get(RUN_CONTEXT):
            problems = run_problems(self)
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
        text = json.dumps(hash_view(self), sort_keys=True)  # options added later count once set
        return hashlib.sha256(text.encode()).hexdigest()[:16]
