"""The env's perception: its detector and VLM backend, the VLM's prompt and per-run state, and
the checks every scene frame passes before anything reads it.

:class:`Perception` builds the detector and the VLM when the run's
:class:`~semx.composition.CompositionPlan` says a phase needs them (at the env's construction,
so that a bad config fails there, not in ``step()`` hours later), resets them with each
episode's seed, and answers a step's detections and a query's VLM result.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

import numpy as np

from semx.composition import CompositionPlan, Needs, plugin_context
from semx.errors import PluginError, Problem, SemxError
from semx.protocols import Action, Detection, Frame, VlmResult
from semx.seeding import derive
from semx.spec import RunSpec


def built_plugin(spec_file: str, where: str, build: Any, /, *args: Any, **kwargs: Any) -> Any:
    """``build(*args, **kwargs)``, with a :class:`~semx.errors.PluginError` it raises prefixed by
    the spec file and the field naming the plugin (``spec.yaml: detector.plugin: ...``), as
    ``semx validate`` reports it."""
    try:
        return build(*args, **kwargs)
    except PluginError as err:
        raise PluginError(str(Problem(spec_file, where, str(err))), kind=err.kind, name=err.name,
                          origin=err.origin) from err


def check_frame(frame: Any, method: str, depth_max_m: float, refuse: Any) -> tuple[Frame, dict[str, int]]:
    """A scene's frame, refused when its images are unusable, repaired where it can be.

    Refused (``refuse(what)``, a :class:`~semx.errors.PluginError` naming the scene plugin): not
    a Frame, a depth that is not a non-empty H×W array, an RGB image of another size. Repaired
    and counted (the returned dict): NaN or infinite depth values (+inf is "nothing in range",
    ``depth_max_m``; NaN and -inf are unknown and become 0, an obstacle at the camera, so the
    state never shows free space that was not measured), and a segmentation that is missing,
    empty or of another shape (all background, -1).
    """
    if not isinstance(frame, Frame):
        raise refuse(f"{type(frame).__name__}, not a Frame")
    depth = frame.depth
    if not isinstance(depth, np.ndarray) or depth.ndim != 2 or depth.size == 0:
        raise refuse(f"depth of shape {getattr(depth, 'shape', None)}, expected a non-empty H×W array")
    rgb = frame.rgb
    if not isinstance(rgb, np.ndarray) or rgb.shape[:2] != depth.shape:
        raise refuse(f"rgb of shape {getattr(rgb, 'shape', None)} for a depth of {depth.shape}")
    fixed: dict[str, int] = {}
    changes: dict[str, Any] = {}
    finite = np.isfinite(depth)
    if not finite.all():
        fixed["depth_nonfinite_frames"] = 1
        fixed["depth_nonfinite_pixels"] = int(depth.size - np.count_nonzero(finite))
        clean = np.where(np.isposinf(depth), depth_max_m, depth)
        changes["depth"] = np.where(np.isfinite(clean), clean, 0.0).astype(np.float32)
    seg = frame.seg
    if not isinstance(seg, np.ndarray) or seg.shape != depth.shape:
        fixed["seg_replaced"] = 1
        changes["seg"] = np.full(depth.shape, -1, dtype=np.int32)
    if not fixed:
        return frame, fixed
    return dataclasses.replace(frame, **changes), fixed


class Perception:
    """The detector and the VLM of one env (see the module doc).

    ``env.step`` raises only for a plugin bug: a VLM backend (or its cache) that raises is a
    ``VlmResult(ok=False, error="internal")`` counted in :attr:`vlm_internal_errors`; a detector
    that raises is a :class:`~semx.errors.PluginError` naming the plugin.
    """

    def __init__(self, spec: RunSpec, registry: Any, scene: Any, plan: CompositionPlan, *, env_index: int = 0,
                 env_count: int = 1, run_dir: str | None = None, source: str = "<spec>"):
        self.spec, self.registry, self.scene, self.plan = spec, registry, scene, plan
        self.env_index, self.env_count, self.run_dir, self.source = env_index, env_count, run_dir, source
        self.detector: Any = None
        self.vlm: Any = None
        self._vlm_state: Any = None  # a checkpoint's backend state, applied when the backend is built
        self._prompt: str | None = None
        self.vlm_internal_errors = 0
        #: frames repaired by :meth:`checked_frame`, by kind (also in each step's ``info["repaired"]``)
        self.repaired: dict[str, int] = {}
        #: the episode's seed: the detector and the VLM are reset with seeds derived from it
        self.episode_seed = 0
        self.last_detections: list[Detection] | None = None

    def build_needed(self, needs: Needs) -> None:
        """Build the detector and the VLM if ``needs`` asks for them."""
        if needs.detector:
            self.ensure_detector()
        if needs.vlm:
            self.ensure_vlm()

    # the detector ---------------------------------------------------------------------------

    def ensure_detector(self) -> Any:
        if self.detector is None:
            d = self.spec.detector
            ctx = plugin_context(self.spec, "detector", env_index=self.env_index, run_dir=self.run_dir)
            self.detector = built_plugin(self.source, "detector.plugin", self.registry.create, "detector", d.plugin,
                                         d.params, ctx, source=self.source, path="detector.params")
            self.detector_call("set_vocabulary", self.scene.object_classes())
            self.detector_call("reset", derive(self.episode_seed, "detector"))
        return self.detector

    def detector_call(self, method: str, *args: Any) -> Any:
        """Call a detector method; an exception from it is a plugin bug, raised as PluginError."""
        try:
            return getattr(self.detector, method)(*args)
        except SemxError:
            raise
        except Exception as err:  # noqa: BLE001 - wrapped so the CLI prints one line naming it
            raise self.registry.plugin_error(
                "detector", self.spec.detector.plugin,
                f"raised in {method}(): {type(err).__name__}: {str(err)[:300]}") from err

    def detections(self, a: Action, frame: Frame, requires: frozenset[str]) -> tuple[list[Detection] | None, bool]:
        """This step's detections (None when the detector does not run) and whether a query called it."""
        run_for_layer = self.plan.detections_wanted(requires) and (
            self.spec.env.detector_runs == "every_step" or a == Action.QUERY)
        run_for_query = a == Action.QUERY and self.plan.query_target == "detector"
        if not (run_for_layer or run_for_query):
            return None, False
        if a == Action.QUERY and not run_for_query and self.last_detections is not None:
            # the query shows the very frame of the step before: its detections stand (running a
            # noisy detector again would pay the objects layer for asking, not for looking)
            return list(self.last_detections), run_for_query
        self.ensure_detector()
        return list(self.detector_call("detect", frame)), run_for_query

    # the VLM --------------------------------------------------------------------------------

    def ensure_vlm(self) -> Any:
        if self.vlm is None:
            from semx.vlm import build_backend

            ctx = plugin_context(self.spec, "vlm_backend", env_index=self.env_index, env_count=self.env_count,
                                 run_dir=self.run_dir)
            self.vlm = built_plugin(self.source, "vlm.plugin", build_backend, self.spec.vlm, self.registry, ctx,
                                    self.run_dir)
            self.vlm.reset(derive(self.episode_seed, "vlm"))
            if self._vlm_state:
                self.load_vlm_state(self._vlm_state)
        return self.vlm

    def vlm_state_dict(self) -> dict[str, Any]:
        """The VLM backend's per-run state (budget counters) for a checkpoint; ``{}`` if it keeps none.

        Optional for backends: one without ``state_dict()`` is simply not saved."""
        if self.vlm is None:
            return dict(self._vlm_state or {})
        get = getattr(self.vlm, "state_dict", None)
        return dict(get()) if callable(get) else {}

    def load_vlm_state(self, state: Mapping[str, Any] | None) -> None:
        """Restore :meth:`vlm_state_dict`; kept until the backend is built when it is not yet."""
        self._vlm_state = dict(state) if state else None
        load = getattr(self.vlm, "load_state_dict", None)
        if self.vlm is not None and state and callable(load):
            load(state)

    def prompt_text(self) -> str:
        if self._prompt is None:
            if self.spec.vlm.prompt:
                self._prompt = self.spec.vlm.prompt
            else:
                from semx.vlm.prompt import DEFAULT_PROMPT

                self._prompt = DEFAULT_PROMPT
        return self._prompt

    def query(self, frame: Frame) -> VlmResult:
        """The VLM's answer to a query of ``frame`` (a backend that raises is an ``internal`` failure)."""
        from semx.protocols import VlmRequest

        backend = self.ensure_vlm()
        vlm: object
        failure: Exception | None
        try:
            vlm = backend.query(VlmRequest(image=frame.rgb, prompt=self.prompt_text(), frame=frame))
        except Exception as err:  # noqa: BLE001 - never an exception out of step for a query
            vlm = None
            failure = err
        else:
            failure = None
        if failure is not None or not isinstance(vlm, VlmResult):
            if failure is None:
                failure = TypeError(f"query() returned {type(vlm).__name__}, not a VlmResult")
            self.vlm_internal_errors += 1
            from semx.vlm import internal_failure

            vlm = internal_failure(failure, self.spec.vlm.params.get("api_key_env"))
        assert isinstance(vlm, VlmResult)
        return vlm

    # frames and episodes --------------------------------------------------------------------

    def checked_frame(self, frame: Any, method: str) -> tuple[Frame, dict[str, int]]:
        """:func:`check_frame` of the scene's frame, its repairs counted in :attr:`repaired`."""
        def refuse(what: str) -> PluginError:
            err: PluginError = self.registry.plugin_error("scene", self.spec.scene.plugin,
                                                          f"returned an unusable frame from {method}(): {what}")
            return err

        frame, fixed = check_frame(frame, method, self.spec.env.depth_max_m, refuse)
        for key, n in fixed.items():
            self.repaired[key] = self.repaired.get(key, 0) + n
        return frame, fixed

    def reset(self, episode_seed: int) -> None:
        """A new episode: the detector and the VLM (those built) reset with seeds derived from it."""
        self.episode_seed = episode_seed
        if self.detector is not None:
            self.detector_call("reset", derive(episode_seed, "detector"))
        if self.vlm is not None:
            self.vlm.reset(derive(episode_seed, "vlm"))
        self.last_detections = None

    def close(self) -> None:
        for part in (self.vlm, self.detector):
            close = getattr(part, "close", None)
            if callable(close):
                close()
        self.vlm = None
        self.detector = None
