"""``ExploreEnv``: the exploration task as a gymnasium environment (``semx/Explore-v0``).

Built from a :class:`~semx.spec.RunSpec`, it composes through the registry:

* the scene plugin (``spec.scene``), which renders a :class:`~semx.protocols.Frame` per step;
* the reward layers (``spec.reward.layers``) in a :class:`~semx.rewards.stack.RewardStack`;
* the detector (``spec.detector``) and the VLM backend (``spec.vlm``), each built only when
  something needs it in some curriculum phase (a layer with a non-zero weight that ``requires``
  it, or ``env.query_target``), and built at construction, so that a bad config fails there.

The observation is the depth state vector of ``env.state_size`` values in ``[0, 1]``
(``docs/state.md``). The action is ``Box(-1, 1, (4,))`` whose argmax picks RotateLeft,
MoveForward, RotateRight or VLM-Query (``env.action_space: continuous``) or ``Discrete(4)``.
A query never moves the agent and does not re-render: it reuses the last frame.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Mapping, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from semx.errors import PluginError, SemxError
from semx.perception.egomap import EGOMAP_SIZE, EgoMap
from semx.protocols import Action, CameraIntrinsics, Detection, Frame, PluginContext, StepContext, VlmResult
from semx.seeding import derive
from semx.spec import EnvSettings, RunSpec, apply_overrides, spec_from_mapping

if TYPE_CHECKING:
    from semx.rewards.stack import RewardStack

ENV_ID = "semx/Explore-v0"


def unwrap_env(env: Any) -> Any:
    """The innermost env under any gymnasium wrappers (``env`` itself when it has none)."""
    return getattr(env, "unwrapped", env)


def depth_state(depth: np.ndarray, n: int, depth_max: float) -> np.ndarray:
    """The depth state vector: N column bins of the frame's central horizontal band.

    Rows ``[H/4, 3H/4)`` form the band; its columns are split into ``n`` contiguous bins of
    (nearly) equal width; each value is the nearest depth in its bin, clipped to ``depth_max``
    and divided by it. See ``docs/state.md``.
    """
    h, w = depth.shape
    band = depth[h // 4 : max(h // 4 + 1, (3 * h) // 4)]
    col_min = band.min(axis=0)
    edges = np.linspace(0, w, n + 1).astype(np.intp)[:-1]
    vec = np.minimum.reduceat(col_min, edges)
    return (np.clip(vec, 0.0, depth_max) / depth_max).astype(np.float32)


_ENV_FIELDS = frozenset(EnvSettings.model_fields)


def _run_spec(spec: RunSpec | Mapping[str, Any] | None, overrides: Sequence[str]) -> RunSpec:
    """A RunSpec from a RunSpec, a mapping of one, or ``None`` (every default), with ``overrides`` on top."""
    if spec is None:
        spec = RunSpec()
    if isinstance(spec, RunSpec):
        if not overrides:
            return spec
        data = spec.model_dump(mode="json")
    elif isinstance(spec, Mapping):
        data = dict(spec)
    elif isinstance(spec, EnvSettings):
        raise SemxError("spec: expected a RunSpec or a mapping of one, not EnvSettings; "
                        "build from the env part alone with ExploreEnv.from_settings(...)")
    else:
        raise SemxError(f"spec: expected a RunSpec or a mapping of one, not {type(spec).__name__}")
    return spec_from_mapping(apply_overrides(data, overrides, "<overrides>"))


#: values appended by ``env.observe_last_action``: the last action one-hot, then its collided flag
LAST_ACTION_SIZE = 5

class ExploreEnv(gym.Env):
    """Semantic exploration in a scene plugin, rewarded by a layered reward (see module doc).

    ``spec`` is a :class:`~semx.spec.RunSpec`, a mapping of one (as in a YAML spec), or ``None``
    (every default); ``overrides`` (``"env.max_steps=50"``) apply on top. The RunSpec is
    :attr:`run_spec` (``spec`` is gymnasium's own :class:`gymnasium.envs.registration.EnvSpec`,
    set by ``gymnasium.make``). :meth:`from_settings` builds from the env part alone.

    ``env.step`` raises only for a bad action or a plugin bug: a VLM backend (or its cache) that
    raises is a ``VlmResult(ok=False, error="internal")`` counted in :attr:`vlm_internal_errors`;
    a detector that raises is a :class:`~semx.errors.PluginError` naming the plugin.
    """

    # gymnasium annotates Env.metadata as an instance variable, though it is read from the class
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 5}  # type: ignore[misc]

    def __init__(
        self,
        spec: RunSpec | Mapping[str, Any] | None = None,
        *,
        registry: Any = None,
        run_dir: str | None = None,
        render_mode: str | None = "rgb_array",
        env_index: int = 0,
        env_count: int = 1,
        overrides: Sequence[str] = (),
    ):
        from semx.registry import Registry

        if render_mode not in (None, "rgb_array"):
            raise SemxError(f"render_mode: only 'rgb_array' is supported, not {render_mode!r}")
        self.run_spec = _run_spec(spec, overrides)
        s = self.run_spec
        self.render_mode = render_mode
        self.registry = registry if registry is not None else Registry()
        self.run_dir = run_dir
        self.env_index = int(env_index)
        #: how many envs of one run share its budgets (env workers); this env is ``env_index`` of them
        self.env_count = max(1, int(env_count))
        e = s.env
        self.camera = CameraIntrinsics(width=e.width, height=e.height, fov_deg=e.fov_deg, height_m=e.camera_height_m)
        self.state_size = e.state_size
        self.depth_max_m = e.depth_max_m
        self.query_target = e.query_target
        self.detector_runs = e.detector_runs
        self.terminate_on_collision = e.terminate_on_collision

        scene_ctx = PluginContext(
            seed=derive(s.seed, "scene", self.env_index), camera=self.camera, run_dir=run_dir,
            extras={"step_size_m": e.step_size_m, "rotation_deg": e.rotation_deg, "renderer": e.renderer,
                    "domain_randomization": e.domain_randomization.model_dump()},
        )
        self.scene = self.registry.create("scene", s.scene.plugin, s.scene.params, scene_ctx, path="scene.params")
        self.renderer: str = getattr(self.scene, "renderer", "unknown")
        #: why the scene renders with it, and the line to show when ``auto`` had to fall back
        self.renderer_reason: str = str(getattr(self.scene, "renderer_reason", "") or "")
        self.renderer_fallback: str | None = getattr(self.scene, "renderer_fallback", None)
        self.stack = self._build_stack()
        self.detector: Any = None
        self.vlm: Any = None
        self._vlm_state: Any = None  # a checkpoint's backend state, applied when the backend is built
        self._prompt: str | None = None
        self.vlm_internal_errors = 0
        #: frames repaired by :meth:`_checked_frame`, by kind (also in each step's ``info["sanitised"]``)
        self.sanitised: dict[str, int] = {}

        self._build_spaces(e)
        self._plan_phases(s)
        self.last_frame: Frame | None = None
        self.t = 0
        self._previous: Action | None = None
        self._seeded = False

    @classmethod
    def from_settings(cls, settings: EnvSettings | Mapping[str, Any], **kwargs: Any) -> ExploreEnv:
        """An env from its env part alone (an :class:`~semx.spec.EnvSettings` or a mapping of one),
        run as ``RunSpec(env=...)``: every other section keeps its full RunSpec default (the
        ``rooms`` scene on ``train``, the paper's three reward layers and curriculum, whose first
        phase sets the weights, ``oracle-seg`` and ``scene-oracle``), exactly as a YAML spec with
        only an ``env:`` section would. ``kwargs`` go to :class:`ExploreEnv`."""
        if isinstance(settings, EnvSettings):
            return cls(RunSpec(env=settings), **kwargs)
        if isinstance(settings, Mapping):
            return cls({"env": dict(settings)}, **kwargs)
        raise SemxError(f"settings: expected EnvSettings or a mapping, not {type(settings).__name__}")

    def _build_spaces(self, e: Any) -> None:
        """The observation (depth state, then the last action and the ego map where observed) and action spaces."""
        self.observe_last_action = e.observe_last_action
        self.egomap = None
        if e.observe_map:
            self.egomap = EgoMap(self.camera, e.step_size_m)
        self._map_features: np.ndarray | None = None
        obs_size = (self.state_size + (LAST_ACTION_SIZE if self.observe_last_action else 0)
                    + (EGOMAP_SIZE if self.egomap is not None else 0))
        self.observation_space = spaces.Box(0.0, 1.0, (obs_size,), dtype=np.float32)
        if e.action_space == "continuous":
            self.action_space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        else:
            self.action_space = spaces.Discrete(4)

    def _plan_phases(self, s: RunSpec) -> None:
        """Start in the curriculum's first phase, and build now what any phase will need."""
        self.max_steps = s.phase_max_steps(0)
        self._scene_ids = self.scene.resolve(s.phase_scenes(0))
        self.stack.set_weights(s.curriculum[0].weights)
        # a layer that no phase weights is never scored (its keypoints, say, would cost time and
        # every weighting makes its term 0); set_phase() weighting it scores it again
        self.stack.set_idle(n for n in self.stack.names
                            if all(float(p.weights.get(n, 0.0)) == 0.0 for p in s.curriculum))
        self.stack.collision_penalty = s.phase_collision_penalty(0)
        # Build the detector and the VLM now if any phase will need them, so that a bad config
        # (a missing API key, an unreadable replay cache) fails here, not in step() hours later.
        planned = frozenset().union(*(self.stack.requires_under(p.weights) for p in s.curriculum))
        self._build_needed(planned)
        # With `agent.relabel: relabel` a later phase re-weights the raw terms stored now, so a
        # detection layer weighted in any phase must score true detections in every phase
        # (a term of 0 because no detector ran would be relabelled as "nothing new in view").
        # The VLM is not called for this: its answers cost money (docs/rewards.md).
        self._detect_always = s.agent.relabel == "relabel" and "detections" in planned
        self._update_channels()

    #: render the segmentation (and ground-truth objects) even when no detector or VLM of this
    #: phase can read it; the evaluator sets it when it measures detections on every frame
    _force_segmentation = False

    @property
    def force_segmentation(self) -> bool:
        return self._force_segmentation

    @force_segmentation.setter
    def force_segmentation(self, on: bool) -> None:
        self._force_segmentation = bool(on)
        self._update_channels()

    @property
    def segmentation_needed(self) -> bool:
        """Whether a frame's segmentation can be read this phase: a detector or a VLM can run
        (the built-in detector and VLM oracles read the ground truth the segmentation gives)."""
        detector, vlm = self._needs(self.stack.requires)
        return self._force_segmentation or detector or vlm or self._detect_always

    def _update_channels(self) -> None:
        """Tell a scene that has the ``segmentation`` hook whether to render that channel."""
        if hasattr(self.scene, "segmentation"):
            self.scene.segmentation = self.segmentation_needed

    # composition --------------------------------------------------------------------------

    def _build_stack(self) -> RewardStack:
        from semx.rewards.stack import RewardStack

        s = self.run_spec
        def context(name: str) -> PluginContext:
            return PluginContext(seed=derive(s.seed, "reward_layer", name, self.env_index), camera=self.camera,
                                 run_dir=self.run_dir)

        layers = {
            layer.name: self.registry.create("reward_layer", layer.plugin_name, layer.params, context(layer.name),
                                             path=f"reward.layers[{i}].params")
            for i, layer in enumerate(s.reward.layers)
        }
        origins = {layer.name: self.registry.origin("reward_layer", layer.plugin_name) for layer in s.reward.layers}
        return RewardStack(layers, collision_penalty=s.reward.collision_penalty, origins=origins)

    @property
    def reward_names(self) -> list[str]:
        """Reward layer names in stack order (the columns of the stored raw terms)."""
        return self.stack.names

    def _needs(self, requires: frozenset[str]) -> tuple[bool, bool]:
        """Whether a detector and a VLM are needed when the layers need ``requires``."""
        return (self.query_target == "detector" or "detections" in requires,
                self.query_target == "vlm" and "vlm" in requires)

    @property
    def needs_detector(self) -> bool:
        return self._needs(self.stack.requires)[0]

    @property
    def needs_vlm(self) -> bool:
        return self._needs(self.stack.requires)[1]

    def _build_needed(self, requires: frozenset[str]) -> None:
        detector, vlm = self._needs(requires)
        if detector:
            self._ensure_detector()
        if vlm:
            self._ensure_vlm()

    def _ensure_detector(self) -> Any:
        if self.detector is None:
            s = self.run_spec
            ctx = PluginContext(seed=derive(s.seed, "detector", self.env_index), camera=self.camera, run_dir=self.run_dir)
            detector = self.registry.create("detector", s.detector.plugin, s.detector.params, ctx, path="detector.params")
            self.detector = detector
            self._detector_call("set_vocabulary", self.scene.object_classes())
            self._detector_call("reset", derive(self._episode_seed, "detector"))
        return self.detector

    def _detector_call(self, method: str, *args: Any) -> Any:
        """Call a detector method; an exception from it is a plugin bug, raised as PluginError."""
        try:
            return getattr(self.detector, method)(*args)
        except SemxError:
            raise
        except Exception as err:  # noqa: BLE001 - wrapped so the CLI prints one line naming it
            raise self.registry.plugin_error(
                "detector", self.run_spec.detector.plugin,
                f"raised in {method}(): {type(err).__name__}: {str(err)[:300]}") from err

    def _checked_frame(self, frame: Any, method: str) -> tuple[Frame, dict[str, int]]:
        """A scene's frame, refused when its images are unusable, repaired where it can be.

        Refused (:class:`~semx.errors.PluginError` naming the scene plugin): not a Frame, a depth
        that is not a non-empty H×W array, an RGB image of another size. Repaired and counted
        (the returned dict, added to :attr:`sanitised`): NaN or infinite depth values (+inf is
        "nothing in range", ``depth_max_m``; NaN and -inf are unknown and become 0, an obstacle
        at the camera, so the state never shows free space that was not measured), and a
        segmentation that is missing, empty or of another shape (all background, -1).
        """
        def refuse(what: str) -> PluginError:
            return self.registry.plugin_error("scene", self.run_spec.scene.plugin,
                                              f"returned an unusable frame from {method}(): {what}")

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
            clean = np.where(np.isposinf(depth), self.depth_max_m, depth)
            changes["depth"] = np.where(np.isfinite(clean), clean, 0.0).astype(np.float32)
        seg = frame.seg
        if not isinstance(seg, np.ndarray) or seg.shape != depth.shape:
            fixed["seg_replaced"] = 1
            changes["seg"] = np.full(depth.shape, -1, dtype=np.int32)
        if not fixed:
            return frame, fixed
        for key, n in fixed.items():
            self.sanitised[key] = self.sanitised.get(key, 0) + n
        return dataclasses.replace(frame, **changes), fixed

    def _ensure_vlm(self) -> Any:
        if self.vlm is None:
            from semx.vlm import build_backend

            s = self.run_spec
            extras = {"budget_share": (self.env_index, self.env_count)} if self.env_count > 1 else {}
            ctx = PluginContext(seed=derive(s.seed, "vlm", self.env_index), camera=self.camera, run_dir=self.run_dir,
                                extras=extras)
            self.vlm = build_backend(s.vlm, self.registry, ctx, self.run_dir)
            self.vlm.reset(derive(self._episode_seed, "vlm"))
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

    def _prompt_text(self) -> str:
        if self._prompt is None:
            if self.run_spec.vlm.prompt:
                self._prompt = self.run_spec.vlm.prompt
            else:
                from semx.vlm.prompt import DEFAULT_PROMPT

                self._prompt = DEFAULT_PROMPT
        return self._prompt

    def set_phase(self, weights: Mapping[str, float], scenes: str | Sequence[str] | None = None,
                  max_steps: int | None = None, collision_penalty: float | None = None) -> None:
        """Switch curriculum phase: new layer weights, and optionally a scene set, an episode length
        and the collision penalty R_C.

        Takes effect at the next reset (weights and R_C at once). ``None`` keeps the current value.
        """
        try:
            self.stack.set_weights(weights)
        except KeyError as err:
            raise SemxError(f"weights: {err.args[0]}; layers: {', '.join(self.reward_names) or 'none'}") from None
        self._build_needed(self.stack.requires)
        self._update_channels()
        if scenes is not None:
            self._scene_ids = self.scene.resolve(scenes)
        if collision_penalty is not None:
            self.stack.collision_penalty = float(collision_penalty)
        if max_steps is not None:
            if int(max_steps) < 1:
                raise SemxError(f"max_steps: must be ≥ 1, not {max_steps}")
            self.max_steps = int(max_steps)

    @property
    def scene_ids(self) -> list[str]:
        return list(self._scene_ids)

    # the gymnasium API --------------------------------------------------------------------

    _episode_seed = 0
    _last_detections: list[Detection] | None = None

    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is None and not self._seeded:
            seed = derive(self.run_spec.seed, "env", self.env_index)
        super().reset(seed=seed)
        self._seeded = True
        options = dict(options or {})
        unknown = sorted(set(options) - {"scene_id"})
        if unknown:
            raise SemxError(f"options: unknown key {unknown[0]!r}; known: scene_id")
        if options.get("scene_id") is not None:
            ids = self.scene.resolve(str(options["scene_id"]))
            if len(ids) != 1:
                raise SemxError(f"options.scene_id: {options['scene_id']!r} names {len(ids)} scenes, not one")
            scene_id = ids[0]
        else:
            scene_id = self._scene_ids[int(self.np_random.integers(len(self._scene_ids)))]
        episode_seed = int(self.np_random.integers(0, 2**31 - 1))
        self._episode_seed = episode_seed
        self.scene.load(scene_id)
        frame, fixed = self._checked_frame(self.scene.reset(episode_seed), "reset")
        self.stack.reset()
        if self.detector is not None:
            self._detector_call("reset", derive(episode_seed, "detector"))
        if self.vlm is not None:
            self.vlm.reset(derive(episode_seed, "vlm"))
        self.last_frame = frame
        self._last_detections = None
        if self.egomap is not None:
            self._map_features = self.egomap.reset(frame)
        self.t = 0
        self._previous = None
        info = {"scene_id": scene_id, "pose": (frame.pose.x, frame.pose.y, frame.pose.yaw),
                "episode_seed": episode_seed, "renderer": self.renderer}
        if fixed:
            info["sanitised"] = fixed
        return self._obs(frame), info

    def _to_action(self, action: Any) -> Action:
        if isinstance(self.action_space, spaces.Discrete):
            try:
                a = int(np.asarray(action).item())
            except (TypeError, ValueError):
                raise SemxError(f"action: expected an integer in 0..3, got {action!r}") from None
            if not 0 <= a < 4:
                raise SemxError(f"action: expected an integer in 0..3, got {a}")
            return Action(a)
        arr = np.asarray(action, dtype=np.float32).reshape(-1)
        if arr.shape != (4,) or not np.all(np.isfinite(arr)):
            raise SemxError(f"action: expected 4 finite values, got shape {arr.shape}")
        return Action(int(np.argmax(arr)))

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self.last_frame is None:
            raise SemxError("env: call reset() before step()")
        a = self._to_action(action)
        fixed: dict[str, int] = {}
        if a == Action.QUERY:
            frame = dataclasses.replace(self.last_frame, collided=False)
        else:
            frame, fixed = self._checked_frame(self.scene.step(a), "step")
        self.t += 1
        info: dict[str, Any] = {"action": int(a), "action_name": a.label, "collided": bool(frame.collided)}
        if fixed:
            info["sanitised"] = fixed

        detections, detector_called = self._step_detections(a, frame)
        if detections is not None:
            info["detections"] = detections
        self._last_detections = detections
        vlm = self._step_vlm(a, frame)
        if vlm is not None:
            info["vlm"] = vlm
        info["detector_called"] = detector_called
        info["detector_ran"] = detections is not None
        info["vlm_queried"] = vlm is not None

        ctx = StepContext(frame=frame, action=a, t=self.t, detections=detections, vlm=vlm,
                          previous_action=self._previous)
        reward, terms, metrics = self.stack.score(ctx)
        info["reward_terms"] = terms
        info["reward_metrics"] = metrics
        info["pose"] = (frame.pose.x, frame.pose.y, frame.pose.yaw)
        info["scene_id"] = frame.scene_id
        self.last_frame = frame
        self._previous = a
        if self.egomap is not None:
            self._map_features = self.egomap.update(frame, moved=a != Action.QUERY, collided=bool(frame.collided))
        terminated = bool(self.terminate_on_collision and frame.collided)
        truncated = bool(self.t >= self.max_steps and not terminated)
        return self._obs(frame), float(reward), terminated, truncated, info

    def _step_detections(self, a: Action, frame: Frame) -> tuple[list[Detection] | None, bool]:
        """This step's detections (None when the detector does not run) and whether a query called it."""
        wants_dets = self._detect_always or "detections" in self.stack.requires
        run_for_layer = wants_dets and (self.detector_runs == "every_step" or a == Action.QUERY)
        run_for_query = a == Action.QUERY and self.query_target == "detector"
        if not (run_for_layer or run_for_query):
            return None, False
        if a == Action.QUERY and not run_for_query and self._last_detections is not None:
            # the query shows the very frame of the step before: its detections stand (running a
            # noisy detector again would pay the objects layer for asking, not for looking)
            return list(self._last_detections), run_for_query
        self._ensure_detector()
        return list(self._detector_call("detect", frame)), run_for_query

    def _step_vlm(self, a: Action, frame: Frame) -> VlmResult | None:
        """The VLM's answer to a query (a backend that raises is an ``internal`` failure); None otherwise."""
        if not (a == Action.QUERY and self.needs_vlm):
            return None
        from semx.protocols import VlmRequest

        backend = self._ensure_vlm()
        vlm: object
        failure: Exception | None
        try:
            vlm = backend.query(VlmRequest(image=frame.rgb, prompt=self._prompt_text(), frame=frame))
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

            vlm = internal_failure(failure, self.run_spec.vlm.params.get("api_key_env"))
        return vlm

    def _obs(self, frame: Frame) -> np.ndarray:
        parts = [depth_state(frame.depth, self.state_size, self.depth_max_m)]
        if self.observe_last_action:
            # a query or a blocked move leaves the depth unchanged: without this a memoryless
            # deterministic policy that once chose such an action would repeat it forever
            extra = np.zeros(LAST_ACTION_SIZE, dtype=np.float32)
            if self._previous is not None:
                extra[int(self._previous)] = 1.0
                extra[4] = float(frame.collided)
            parts.append(extra)
        if self.egomap is not None:
            assert self._map_features is not None, "reset() sets the map features when there is an egomap"
            parts.append(self._map_features)
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def render(self) -> np.ndarray | None:
        if self.last_frame is None:
            return None
        return self.last_frame.rgb

    def close(self) -> None:
        for part in (self.vlm, self.detector, getattr(self, "scene", None)):
            close = getattr(part, "close", None)
            if callable(close):
                close()
        self.vlm = None
        self.detector = None
        super().close()


def make_env(spec: RunSpec, run_dir: str | Path | None = None, registry: Any = None) -> ExploreEnv:
    """A run's env: built from its spec, with the run folder for the plugins' files (caches)."""
    return ExploreEnv(spec, run_dir=str(run_dir) if run_dir is not None else None, registry=registry)


_ENV_KWARGS = frozenset({"registry", "run_dir", "render_mode", "env_index", "env_count", "overrides"})


def make(spec: RunSpec | EnvSettings | Mapping[str, Any] | None = None, **kwargs: Any) -> ExploreEnv:
    """Entry point of ``semx/Explore-v0``.

    ``gymnasium.make("semx/Explore-v0", spec=...)`` takes a RunSpec, a mapping of one, the env
    part alone as an EnvSettings, or nothing. ``env=`` gives the env part (an EnvSettings or a
    mapping), and further keywords that are ``env`` field names set those fields::

        gymnasium.make("semx/Explore-v0", spec=run_spec)
        gymnasium.make("semx/Explore-v0", env=EnvSettings(width=64, height=48, state_size=16))
        gymnasium.make("semx/Explore-v0", width=64, height=48, state_size=16, max_steps=50)

    With ``env=`` or env field keywords, they replace or update the env part of ``spec``
    (the RunSpec defaults when ``spec`` is not given). ``registry``, ``run_dir``,
    ``render_mode``, ``env_index`` and ``overrides`` go to :class:`ExploreEnv`; any other
    keyword is an error.
    """
    from semx.errors import did_you_mean

    if isinstance(spec, EnvSettings):
        spec = RunSpec(env=spec)
    env_part = kwargs.pop("env", None)
    fields = {k: kwargs.pop(k) for k in list(kwargs) if k in _ENV_FIELDS}
    unknown = sorted(set(kwargs) - _ENV_KWARGS)
    if unknown:
        known = sorted(_ENV_KWARGS | _ENV_FIELDS | {"spec", "env"})
        raise SemxError(f"{ENV_ID}: unknown keyword {unknown[0]!r}{did_you_mean(unknown[0], known)}; "
                        "give spec=, env=, an env field, or one of " + ", ".join(sorted(_ENV_KWARGS)))
    if env_part is not None or fields:
        data = _run_spec(spec, ()).model_dump(mode="json")
        if isinstance(env_part, EnvSettings):
            data["env"] = env_part.model_dump(mode="json")
        elif isinstance(env_part, Mapping):
            data["env"] = dict(env_part)
        elif env_part is not None:
            raise SemxError(f"env: expected EnvSettings or a mapping, not {type(env_part).__name__}")
        data["env"] = {**data["env"], **fields}
        spec = spec_from_mapping(data)
    return ExploreEnv(spec, **kwargs)


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="semx.env:make")
