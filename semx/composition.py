"""The composition plan: what a run builds, and what each curriculum phase needs of it.

One pure function of a :class:`~semx.spec.RunSpec` (and the ``requires`` its reward layers
declare) answers, for the env (:class:`semx.env.ExploreEnv`), for ``semx validate``
(:func:`semx.validation.spec_plugin_problems`) and for the evaluator alike:

* which layers no phase weights (idle: never scored);
* whether a phase needs the detector (``env.query_target: detector``, or a weighted layer that
  requires ``detections``) and the VLM (``env.query_target: vlm`` and a weighted layer that
  requires ``vlm``), and so whether its frames need the segmentation channel;
* the :class:`~semx.protocols.PluginContext` each plugin is built with (seed, camera, run
  folder, extras), and the spec fields that name each plugin (for error messages).

Nothing here builds a plugin or imports one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterator, Literal, Mapping

from semx.protocols import CameraIntrinsics, PluginContext
from semx.seeding import derive

if TYPE_CHECKING:
    from semx.spec import RunSpec

#: what a context is for: the env's own plugins, a check that builds a plugin only to test
#: it (``semx validate``), or the evaluator's measuring detector
Purpose = Literal["env", "check", "eval"]


def camera_of(spec: RunSpec) -> CameraIntrinsics:
    """The camera of the spec's env section."""
    e = spec.env
    return CameraIntrinsics(width=e.width, height=e.height, fov_deg=e.fov_deg, height_m=e.camera_height_m)


def scene_extras(spec: RunSpec) -> dict[str, Any]:
    """The motion and rendering settings a scene plugin receives in its context's ``extras``."""
    e = spec.env
    return {"step_size_m": e.step_size_m, "rotation_deg": e.rotation_deg, "renderer": e.renderer,
            "domain_randomization": e.domain_randomization.model_dump()}


def plugin_context(spec: RunSpec, kind: str, *, name: str | None = None, env_index: int = 0, env_count: int = 1,
                   run_dir: str | None = None, purpose: Purpose = "env") -> PluginContext:
    """The context plugin ``kind`` (a reward layer: the one called ``name``) is built with.

    ``env``: seeded per kind (and layer) and env index, with the run folder; a VLM backend of
    one of ``env_count`` envs is told its share of a budget. ``check``: the spec's seed, no
    run folder. ``eval``: the evaluator's own plugin of that kind, seeded apart from the env's.
    """
    camera = camera_of(spec)
    extras = scene_extras(spec) if kind == "scene" and purpose != "eval" else {}
    if purpose == "check":
        return PluginContext(seed=int(spec.seed), camera=camera, extras=extras)
    if purpose == "eval":
        return PluginContext(seed=derive(spec.seed, f"eval-{kind}"), camera=camera)
    if kind == "vlm_backend" and env_count > 1:
        extras = {"budget_share": (int(env_index), int(env_count))}
    key = "vlm" if kind == "vlm_backend" else kind
    seed = derive(spec.seed, key, name, env_index) if name is not None else derive(spec.seed, key, env_index)
    return PluginContext(seed=seed, camera=camera, run_dir=run_dir, extras=extras)


@dataclass(frozen=True)
class PluginField:
    """One plugin a spec names: its kind, name and params, and the spec fields that hold them."""

    kind: str
    name: str
    params: Mapping[str, Any]
    path: str  # "detector", "reward.layers[1]"
    field: str  # the field naming the plugin under ``path``: "plugin" or (a built-in layer) "name"

    @property
    def where(self) -> str:
        """``detector.plugin``: where an error about the plugin itself points."""
        return f"{self.path}.{self.field}"


def plugin_fields(spec: RunSpec) -> Iterator[PluginField]:
    """Every plugin the spec names: scene, detector, VLM backend, reward layers, evaluation
    baselines (the order ``semx validate`` reports them in)."""
    yield PluginField("scene", spec.scene.plugin, spec.scene.params, "scene", "plugin")
    yield PluginField("detector", spec.detector.plugin, spec.detector.params, "detector", "plugin")
    yield PluginField("vlm_backend", spec.vlm.plugin, spec.vlm.params, "vlm", "plugin")
    for i, layer in enumerate(spec.reward.layers):
        yield PluginField("reward_layer", layer.plugin_name, layer.params, f"reward.layers[{i}]",
                          "plugin" if layer.plugin else "name")
    for i, base in enumerate(spec.eval.baselines):
        yield PluginField("baseline", base.name, base.params, f"eval.baselines[{i}]", "name")


def run_detects_always(spec: RunSpec) -> bool:
    """Whether a training run of ``spec`` needs true detections in every phase: with
    ``agent.relabel: relabel`` a later phase re-weights the raw terms stored now, so a detection
    layer weighted in any phase must score real detections in every phase (a term of 0 because
    no detector ran would be relabelled as "nothing new in view"). The trainer's env factories
    pass it to the env as ``detect_always``."""
    return spec.agent.relabel == "relabel"


@dataclass(frozen=True)
class Needs:
    """What the layers weighted in one phase need built and rendered."""

    requires: frozenset[str]  # "detections", "vlm"
    detector: bool
    vlm: bool


@dataclass(frozen=True)
class CompositionPlan:
    """What a run needs of its detector, VLM and segmentation, phase by phase (see module doc).

    Built by :func:`plan_composition`; :meth:`needs_under` answers for any weighting (a phase
    set with weights the curriculum does not list, as the evaluator does).
    """

    query_target: str
    layer_requires: Mapping[str, frozenset[str]]
    phases: tuple[Needs, ...]
    #: layers that no phase weights: never scored (their term is 0 under every weighting)
    idle: frozenset[str]
    #: detection layers are scored with real detections in every phase (``detect_always`` and
    #: some phase weights a layer that requires detections); the VLM is never called for this
    detections_always: bool = False

    def requires_under(self, weights: Mapping[str, float]) -> frozenset[str]:
        """What the layers that ``weights`` weight non-zero require."""
        need: set[str] = set()
        for name, requires in self.layer_requires.items():
            if float(weights.get(name, 0.0)) != 0.0:
                need |= set(requires)
        return frozenset(need)

    def needs(self, requires: frozenset[str]) -> Needs:
        """The rule: a detector for ``query_target: detector`` or a layer needing detections; a
        VLM for ``query_target: vlm`` and a layer needing its answers."""
        return Needs(requires, self.query_target == "detector" or "detections" in requires,
                     self.query_target == "vlm" and "vlm" in requires)

    def needs_under(self, weights: Mapping[str, float]) -> Needs:
        return self.needs(self.requires_under(weights))

    def query_useful(self, weights: Mapping[str, float], detector_on_query: bool) -> bool:
        """Whether a query can earn anything under ``weights``: its VLM answer read by a weighted
        layer, or (``query_target: detector`` with the detector run ``on_query``) its detections."""
        requires = self.requires_under(weights)
        if self.query_target == "vlm":
            return "vlm" in requires
        return self.query_target == "detector" and detector_on_query and "detections" in requires

    def segmentation(self, requires: frozenset[str]) -> bool:
        """Whether frames need the segmentation channel: a detector or a VLM may read them (the
        built-in oracles read the ground truth it gives)."""
        n = self.needs(requires)
        return n.detector or n.vlm or self.detections_always

    def detections_wanted(self, requires: frozenset[str]) -> bool:
        """Whether the layers want this phase's detections scored (a query aside)."""
        return self.detections_always or "detections" in requires

    @property
    def detector(self) -> bool:
        """Whether some phase needs the detector (then it is built with the env)."""
        return any(p.detector for p in self.phases)

    @property
    def vlm(self) -> bool:
        """Whether some phase needs the VLM (then it is built with the env)."""
        return any(p.vlm for p in self.phases)


def plan_composition(spec: RunSpec, layer_requires: Mapping[str, frozenset[str]], *,
                     detect_always: bool = False) -> CompositionPlan:
    """The plan of ``spec`` whose layers (by name) require ``layer_requires``.

    ``detect_always`` (:func:`run_detects_always` for a relabelling training run) scores the
    detection layers with real detections in every phase once some phase weights one.
    """
    requires = {name: frozenset(r) for name, r in layer_requires.items()}
    base = CompositionPlan(spec.env.query_target, requires, (), frozenset())
    phases = tuple(base.needs_under(p.weights) for p in spec.curriculum)
    idle = frozenset(layer.name for layer in spec.reward.layers
                     if all(float(p.weights.get(layer.name, 0.0)) == 0.0 for p in spec.curriculum))
    planned = frozenset().union(*(p.requires for p in phases))
    return CompositionPlan(spec.env.query_target, requires, phases, idle,
                           bool(detect_always and "detections" in planned))
