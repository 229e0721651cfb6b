"""Checking a spec's plugins before a run: ``semx validate``, and the checks ``semx train`` and
the ablation runner make before anything starts.

:func:`spec_plugin_problems` loads every plugin a :class:`~semx.spec.RunSpec` names, validates
its params, builds its scene and resolves every scene selector with it; with ``build`` it also
builds the reward layers and, where the run's :class:`~semx.composition.CompositionPlan` says
a phase needs them, the detector and the VLM backend, as the env would. Each failure is a
:class:`~semx.errors.Problem` naming its field (``spec.yaml: detector.plugin: ...``).
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

from semx.composition import plan_composition, plugin_context, plugin_fields
from semx.errors import PluginError, Problem, SemxError, SpecError
from semx.protocols import CameraIntrinsics, PluginContext

if TYPE_CHECKING:
    from semx.registry import Registry


def check_context(spec: Any = None, kind: str = "scene") -> PluginContext:
    """A :class:`PluginContext` like the env's, for building a plugin only to check it (the
    spec's camera and, for a scene, its motion: :func:`semx.composition.plugin_context`)."""
    if spec is None:
        return PluginContext(camera=CameraIntrinsics(width=64, height=48, fov_deg=90.0))
    return plugin_context(spec, kind, purpose="check")


def close_quietly(obj: Any) -> None:
    """``obj.close()`` when it has one; a failure to close a checked instance is not its problem."""
    close = getattr(obj, "close", None)
    if callable(close):
        try:
            close()
        except Exception:  # noqa: BLE001
            pass


def _selectors(spec: Any) -> list[tuple[str, Any]]:
    out = [("scene.scenes", spec.scene.scenes)]
    out += [(f"curriculum[{i}].scenes", p.scenes) for i, p in enumerate(spec.curriculum) if p.scenes is not None]
    out.append(("eval.scenes", spec.eval.scenes))
    return out


def _scene_problems(spec: Any, registry: Registry, source: str) -> list[Problem]:
    """Build the scene plugin and resolve every scene selector of the spec with it.

    Results are kept on the registry, so checking many specs with one scene (an ablation grid)
    builds it once."""
    memo = registry._selector_memo
    scene_key = json.dumps([spec.scene.plugin, spec.scene.params, spec.env.model_dump(mode="json")],
                           sort_keys=True, default=str)
    pending = [(path, sel) for path, sel in _selectors(spec)
               if json.dumps([scene_key, sel]) not in memo]
    if pending:
        try:
            scene = registry.create("scene", spec.scene.plugin, spec.scene.params, check_context(spec),
                                    source=source, path="scene.params")
        except SpecError as err:
            return list(err.problems)
        except PluginError as err:
            return [Problem(source, "scene.plugin", str(err))]
        try:
            for _path, sel in pending:
                try:
                    scene.resolve(sel)
                    memo[json.dumps([scene_key, sel])] = None
                except SemxError as err:
                    memo[json.dumps([scene_key, sel])] = str(err)
                except Exception as err:  # noqa: BLE001 - a scene plugin bug
                    memo[json.dumps([scene_key, sel])] = (
                        f"scene plugin {spec.scene.plugin!r} raised in resolve(): {type(err).__name__}: {err}")
        finally:
            close_quietly(scene)
    problems = []
    for path, sel in _selectors(spec):
        message = memo.get(json.dumps([scene_key, sel]))
        if message:
            problems.append(Problem(source, path, message))
    return problems


def _declares_identity(registry: Registry, vlm: Any) -> bool:
    """Whether the VLM backend declares ``backend_name`` and ``model`` without being built, so
    that a replay cache never builds it (the rule of :func:`semx.vlm.build_backend`)."""
    try:
        factory = registry.load("vlm_backend", vlm.plugin)
        params = registry.validate_params("vlm_backend", vlm.plugin, vlm.params, path="vlm.params")
    except (SpecError, PluginError):
        return False
    model = getattr(params, "model", None)
    if model is None:
        model = getattr(factory, "model", None)
    return isinstance(getattr(factory, "backend_name", None), str) and isinstance(model, str)


def _instance_problems(spec: Any, registry: Registry, source: str) -> list[Problem]:
    """Build the reward layers, and the detector and VLM backend where a phase needs them, with
    the spec's params, as ``semx train`` would; each failure names its field."""
    problems: list[Problem] = []
    built: list[Any] = []
    fields = {(f.kind, f.path): f for f in plugin_fields(spec)}

    def build(kind: str, path: str) -> Any:
        f = fields[(kind, path)]
        try:
            obj = registry.create(kind, f.name, f.params, check_context(spec, kind), source=source,
                                  path=f"{path}.params")
        except SpecError as err:
            problems.extend(err.problems)
            return None
        except PluginError as err:
            problems.append(Problem(source, f.where, str(err)))
            return None
        built.append(obj)
        return obj

    try:
        requires = {}
        for i, layer in enumerate(spec.reward.layers):
            obj = build("reward_layer", f"reward.layers[{i}]")
            if obj is not None:
                requires[layer.name] = frozenset(getattr(obj, "requires", frozenset()))
        plan = plan_composition(spec, requires)
        if plan.detector:
            build("detector", "detector")
        if plan.vlm and not (spec.vlm.cache.mode == "replay" and _declares_identity(registry, spec.vlm)):
            build("vlm_backend", "vlm")
    finally:
        for obj in built:
            close_quietly(obj)
    return problems


def spec_plugin_problems(spec: Any, registry: Registry, source: str = "<spec>", *, build: bool = False) -> list[Problem]:
    """Load every plugin a :class:`~semx.spec.RunSpec` names and validate its params; build its
    scene plugin and resolve every scene selector (``scene.scenes``, each phase's ``scenes``,
    ``eval.scenes``) with it.

    With ``build`` (``semx validate``), also build the reward layers, and the detector and VLM
    backend when a phase needs them, with the spec's params, and check each instance against
    its protocol. Returns a list of :class:`~semx.errors.Problem`; empty when all is well.
    """
    problems: list[Problem] = []
    for f in plugin_fields(spec):
        try:
            registry.validate_params(f.kind, f.name, f.params, source=source, path=f"{f.path}.params")
        except SpecError as err:
            problems.extend(err.problems)
        except PluginError as err:
            problems.append(Problem(source, f.where, str(err)))
    if problems:
        return problems
    problems = _scene_problems(spec, registry, source)
    if build and not problems:
        problems = _instance_problems(spec, registry, source)
    return problems
