"""``ExploreEnv``: the exploration task as a gymnasium environment, the paper's state alone.

Built from a :class:`~semx.spec.RunSpec`, it composes through the registry, as the run's
:class:`~semx.composition.CompositionPlan` says:

* the scene plugin (``spec.scene``), which renders a :class:`~semx.protocols.Frame` per step;
* the reward layers (``spec.reward.layers``) in a :class:`~semx.rewards.stack.RewardStack`;
* its :class:`~semx.env.perception.Perception`: the detector (``spec.detector``) and the VLM
  backend (``spec.vlm``), each built only when something needs it in some curriculum phase (a
  layer with a non-zero weight that ``requires`` it, or ``env.query_target``), and built at
  construction, so that a bad config fails there.

The observation is the depth state vector of ``env.state_size`` values in ``[0, 1]``
(``docs/state.md``); the extras ``env.observe_last_action`` and ``env.observe_map`` add are
gymnasium wrappers (:mod:`semx.env.wrappers`), applied by :func:`semx.env.make` and
:func:`semx.env.make_env`. The action is ``Box(-1, 1, (4,))`` whose argmax picks RotateLeft,
MoveForward, RotateRight or VLM-Query (``env.action_space: continuous``) or ``Discrete(4)``.
A query never moves the agent and does not re-render: it reuses the last frame.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any, ClassVar, Mapping, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from semx.composition import camera_of, plan_composition, plugin_context
from semx.env.actions import action_mask, decode_action
from semx.env.perception import Perception, built_plugin
from semx.env.state import state_reducer
from semx.errors import SemxError
from semx.protocols import Action, Frame, StepContext, VlmResult
from semx.seeding import derive
from semx.spec import EnvSettings, RunSpec, apply_overrides, spec_from_mapping

if TYPE_CHECKING:
    from semx.rewards.stack import RewardStack

ENV_ID = "semx/Explore-v0"


def unwrap_env(env: Any) -> Any:
    """The innermost env under any gymnasium wrappers (``env`` itself when it has none)."""
    return getattr(env, "unwrapped", env)


def run_spec_of(spec: RunSpec | Mapping[str, Any] | None, overrides: Sequence[str] = ()) -> RunSpec:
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


def build_stack(spec: RunSpec, registry: Any, *, env_index: int = 0, run_dir: str | None = None,
                source: str = "<spec>") -> RewardStack:
    """The spec's reward layers in a :class:`~semx.rewards.stack.RewardStack`."""
    from semx.composition import plugin_fields
    from semx.rewards.stack import RewardStack

    fields = [f for f in plugin_fields(spec) if f.kind == "reward_layer"]
    layers = {}
    for layer, where in zip(spec.reward.layers, fields):
        ctx = plugin_context(spec, "reward_layer", name=layer.name, env_index=env_index, run_dir=run_dir)
        layers[layer.name] = built_plugin(source, where.where, registry.create, "reward_layer", layer.plugin_name,
                                          layer.params, ctx, source=source, path=f"{where.path}.params")
    origins = {layer.name: registry.origin("reward_layer", layer.plugin_name) for layer in spec.reward.layers}
    return RewardStack(layers, collision_penalty=spec.reward.collision_penalty, origins=origins)


class ExploreEnv(gym.Env):
    """Semantic exploration in a scene plugin, rewarded by a layered reward (see module doc).

    ``spec`` is a :class:`~semx.spec.RunSpec`, a mapping of one (as in a YAML spec), or ``None``
    (every default); ``overrides`` (``"env.max_steps=50"``) apply on top. The RunSpec is
    :attr:`run_spec` (``spec`` is gymnasium's own :class:`gymnasium.envs.registration.EnvSpec`,
    set by ``gymnasium.make``). :meth:`from_settings` builds from the env part alone.

    ``detect_always`` scores the detection layers with real detections in every phase once some
    phase weights one (a run that relabels its stored terms at a phase change needs it:
    :func:`semx.composition.run_detects_always`). ``source`` names the spec in the errors of a
    plugin that fails to build (``spec.yaml: detector.plugin: ...``).
    """

    # gymnasium annotates Env.metadata as an instance variable, though it is read from the class
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 5}  # type: ignore[misc]

    def __init__(self, spec: RunSpec | Mapping[str, Any] | None = None, *, registry: Any = None,
                 run_dir: str | None = None, render_mode: str | None = "rgb_array", env_index: int = 0,
                 env_count: int = 1, overrides: Sequence[str] = (), detect_always: bool = False,
                 source: str = "<spec>"):
        from semx.registry import Registry

        if render_mode not in (None, "rgb_array"):
            raise SemxError(f"render_mode: only 'rgb_array' is supported, not {render_mode!r}")
        self.run_spec = s = run_spec_of(spec, overrides)
        self.render_mode = render_mode
        self.registry = registry if registry is not None else Registry()
        self.run_dir = run_dir
        self.env_index = int(env_index)
        #: how many envs of one run share its budgets (env workers); this env is ``env_index`` of them
        self.env_count = max(1, int(env_count))
        e = s.env
        self.camera = camera_of(s)
        self.state_size = e.state_size
        self.depth_max_m = e.depth_max_m
        self._state = state_reducer(e.state_reduction, e.state_size, e.depth_max_m, self.camera)
        self.query_target = e.query_target
        self.detector_runs = e.detector_runs
        self.mask_query = e.mask_query
        self.terminate_on_collision = e.terminate_on_collision
        ctx = plugin_context(s, "scene", env_index=self.env_index, run_dir=run_dir)
        self.scene = built_plugin(source, "scene.plugin", self.registry.create, "scene", s.scene.plugin,
                                  s.scene.params, ctx, source=source, path="scene.params")
        self.renderer: str = getattr(self.scene, "renderer", "unknown")
        #: why the scene renders with it, and the line to show when ``auto`` had to fall back
        self.renderer_reason: str = str(getattr(self.scene, "renderer_reason", "") or "")
        self.renderer_fallback: str | None = getattr(self.scene, "renderer_fallback", None)
        self.stack = build_stack(s, self.registry, env_index=self.env_index, run_dir=run_dir, source=source)
        self.composition = plan_composition(s, {n: getattr(layer, "requires", frozenset())
                                         for n, layer in self.stack.layers.items()}, detect_always=detect_always)
        self.perception = Perception(s, self.registry, self.scene, self.composition, env_index=self.env_index,
                                     env_count=self.env_count, run_dir=run_dir, source=source)
        self.observation_space = spaces.Box(0.0, 1.0, (self.state_size,), dtype=np.float32)
        self.action_space = (spaces.Box(-1.0, 1.0, (4,), dtype=np.float32) if e.action_space == "continuous"
                             else spaces.Discrete(4))
        self._start_first_phase(s)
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
        only an ``env:`` section would. ``kwargs`` go to :class:`ExploreEnv`. The env is bare:
        :func:`semx.env.wrappers.observe` adds the extras the settings' ``observe_*`` name."""
        if isinstance(settings, EnvSettings):
            return cls(RunSpec(env=settings), **kwargs)
        if isinstance(settings, Mapping):
            return cls({"env": dict(settings)}, **kwargs)
        raise SemxError(f"settings: expected EnvSettings or a mapping, not {type(settings).__name__}")

    def _start_first_phase(self, s: RunSpec) -> None:
        """Start in the curriculum's first phase, and build now what any phase will need."""
        self.max_steps = s.phase_max_steps(0)
        self._scene_ids = self.scene.resolve(s.phase_scenes(0))
        self.stack.set_weights(s.curriculum[0].weights)
        # a layer that no phase weights is never scored (its keypoints, say, would cost time and
        # every weighting makes its term 0); set_phase() weighting it scores it again
        self.stack.set_idle(self.composition.idle)
        self.stack.collision_penalty = s.phase_collision_penalty(0)
        self.query_masked = self._masks_query(s.curriculum[0].weights)
        # a bad config (a missing API key, an unreadable replay cache) fails here, not in step()
        if self.composition.detector:
            self.perception.ensure_detector()
        if self.composition.vlm:
            self.perception.ensure_vlm()
        self._update_channels()

    # what this phase needs ----------------------------------------------------------------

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
        return self._force_segmentation or self.composition.segmentation(self.requires)

    def _update_channels(self) -> None:
        """Tell a scene that has the ``segmentation`` hook whether to render that channel."""
        if hasattr(self.scene, "segmentation"):
            self.scene.segmentation = self.segmentation_needed

    @property
    def reward_names(self) -> list[str]:
        """Reward layer names in stack order (the columns of the stored raw terms)."""
        return self.stack.names

    @property
    def requires(self) -> frozenset[str]:
        """What the layers this phase weights require ("detections", "vlm")."""
        return self.composition.requires_under(self.stack.weights)

    @property
    def needs_detector(self) -> bool:
        return self.composition.needs(self.requires).detector

    @property
    def needs_vlm(self) -> bool:
        return self.composition.needs(self.requires).vlm

    # perception, as the env's own attributes (checkpoints, workers and the evaluator read them)

    @property
    def detector(self) -> Any:
        return self.perception.detector

    @property
    def vlm(self) -> Any:
        return self.perception.vlm

    @property
    def vlm_internal_errors(self) -> int:
        return self.perception.vlm_internal_errors

    @property
    def repaired(self) -> dict[str, int]:
        """Frames repaired so far, by kind (also in each step's ``info["repaired"]``)."""
        return self.perception.repaired

    @property
    def _episode_seed(self) -> int:
        return self.perception.episode_seed

    def vlm_state_dict(self) -> dict[str, Any]:
        """The VLM backend's per-run state (budget counters) for a checkpoint; ``{}`` if it keeps none."""
        return self.perception.vlm_state_dict()

    def load_vlm_state(self, state: Mapping[str, Any] | None) -> None:
        """Restore :meth:`vlm_state_dict`; kept until the backend is built when it is not yet."""
        self.perception.load_vlm_state(state)

    def _ensure_vlm(self) -> Any:
        return self.perception.ensure_vlm()

    def _prompt_text(self) -> str:
        return self.perception.prompt_text()

    def set_phase(self, weights: Mapping[str, float], scenes: str | Sequence[str] | None = None,
                  max_steps: int | None = None, collision_penalty: float | None = None) -> bool:
        """Switch curriculum phase: new layer weights, and optionally a scene set, an episode length
        and the collision penalty R_C. Returns whether the phase masks the query (``env.mask_query``).

        Takes effect at the next reset (weights, R_C and the mask at once). ``None`` keeps the current value.
        """
        try:
            self.stack.set_weights(weights)
        except KeyError as err:
            raise SemxError(f"weights: {err.args[0]}; layers: {', '.join(self.reward_names) or 'none'}") from None
        self.perception.build_needed(self.composition.needs(self.requires))
        self._update_channels()
        if scenes is not None:
            self._scene_ids = self.scene.resolve(scenes)
        if collision_penalty is not None:
            self.stack.collision_penalty = float(collision_penalty)
        if max_steps is not None:
            if int(max_steps) < 1:
                raise SemxError(f"max_steps: must be ≥ 1, not {max_steps}")
            self.max_steps = int(max_steps)
        self.query_masked = self._masks_query(weights)
        return self.query_masked

    def _masks_query(self, weights: Mapping[str, float]) -> bool:
        return self.mask_query and not self.composition.query_useful(weights, self.detector_runs == "on_query")

    @property
    def scene_ids(self) -> list[str]:
        return list(self._scene_ids)

    # the gymnasium API --------------------------------------------------------------------

    def _scene_for(self, options: Mapping[str, Any] | None) -> str:
        options = dict(options or {})
        unknown = sorted(set(options) - {"scene_id"})
        if unknown:
            raise SemxError(f"options: unknown key {unknown[0]!r}; known: scene_id")
        if options.get("scene_id") is not None:
            ids = self.scene.resolve(str(options["scene_id"]))
            if len(ids) != 1:
                raise SemxError(f"options.scene_id: {options['scene_id']!r} names {len(ids)} scenes, not one")
            return str(ids[0])
        return str(self._scene_ids[int(self.np_random.integers(len(self._scene_ids)))])

    def reset(self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is None and not self._seeded:
            seed = derive(self.run_spec.seed, "env", self.env_index)
        super().reset(seed=seed)
        self._seeded = True
        scene_id = self._scene_for(options)
        episode_seed = int(self.np_random.integers(0, 2**31 - 1))
        self.perception.episode_seed = episode_seed
        self.scene.load(scene_id)
        frame, fixed = self.perception.checked_frame(self.scene.reset(episode_seed), "reset")
        self.stack.reset()
        self.perception.reset(episode_seed)
        self.last_frame = frame
        self.t = 0
        self._previous = None
        info = {"scene_id": scene_id, "pose": (frame.pose.x, frame.pose.y, frame.pose.yaw),
                "episode_seed": episode_seed, "renderer": self.renderer}
        if fixed:
            info["repaired"] = fixed
        return self._obs(frame), info

    def _to_action(self, action: Any) -> Action:
        return decode_action(self.action_space, action, self.query_masked)

    def action_masks(self) -> np.ndarray:
        """The actions this phase allows (all but VLM-Query where ``env.mask_query`` masks it)."""
        return action_mask(self.query_masked)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self.last_frame is None:
            raise SemxError("env: call reset() before step()")
        a = self._to_action(action)
        fixed: dict[str, int] = {}
        if a == Action.QUERY:
            frame = dataclasses.replace(self.last_frame, collided=False)
        else:
            frame, fixed = self.perception.checked_frame(self.scene.step(a), "step")
        self.t += 1
        info: dict[str, Any] = {"action": int(a), "action_name": a.label, "collided": bool(frame.collided)}
        if fixed:
            info["repaired"] = fixed
        detections, detector_called = self.perception.detections(a, frame, self.requires)
        if detections is not None:
            info["detections"] = detections
        self.perception.last_detections = detections
        vlm: VlmResult | None = self.perception.query(frame) if a == Action.QUERY and self.needs_vlm else None
        if vlm is not None:
            info["vlm"] = vlm
        info.update(detector_called=detector_called, detector_ran=detections is not None, vlm_queried=vlm is not None)
        ctx = StepContext(frame=frame, action=a, t=self.t, detections=detections, vlm=vlm,
                          previous_action=self._previous)
        reward, terms, metrics = self.stack.score(ctx)
        info.update(reward_terms=terms, reward_metrics=metrics, pose=(frame.pose.x, frame.pose.y, frame.pose.yaw),
                    scene_id=frame.scene_id)
        self.last_frame = frame
        self._previous = a
        terminated = bool(self.terminate_on_collision and frame.collided)
        truncated = bool(self.t >= self.max_steps and not terminated)
        return self._obs(frame), float(reward), terminated, truncated, info

    def _obs(self, frame: Frame) -> np.ndarray:
        return self._state(frame.depth)

    def render(self) -> np.ndarray | None:
        if self.last_frame is None:
            return None
        return self.last_frame.rgb

    def close(self) -> None:
        perception = getattr(self, "perception", None)
        if perception is not None:
            perception.close()
        close = getattr(getattr(self, "scene", None), "close", None)
        if callable(close):
            close()
        super().close()
