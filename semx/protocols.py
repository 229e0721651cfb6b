"""The contracts between semx and its plugins, and the data that crosses them.

There are four plugin kinds, one entry-point group each:

============  ======================  =========================================
kind          entry-point group       protocol
============  ======================  =========================================
scene         ``semx.scenes``         :class:`Scene`
reward_layer  ``semx.reward_layers``  :class:`RewardLayer`
detector      ``semx.detectors``      :class:`Detector`
vlm_backend   ``semx.vlm_backends``   :class:`VlmBackend`
============  ======================  =========================================

An entry point names a *factory*, normally a class. The factory has a class attribute ``Params``
(a pydantic model, validated by the registry; subclass :class:`PluginParams` for the run spec's
strict rules) and is called as
``factory(params, ctx)`` with the validated params and a :class:`PluginContext`. The returned
object must satisfy the kind's protocol; the registry checks that at load time.

The data classes here are plain and NumPy-backed so that every plugin kind, in any package,
speaks the same language without importing the rest of semx.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np
from pydantic import BaseModel

# the base of a plugin's Params, importable from here with the protocols it serves
from semx.config.base import PluginParams as PluginParams

# --------------------------------------------------------------------------------------------
# Actions
# --------------------------------------------------------------------------------------------


class Action(enum.IntEnum):
    """The four discrete actions of the paper, in the order of the actor's output vector."""

    ROTATE_LEFT = 0
    MOVE_FORWARD = 1
    ROTATE_RIGHT = 2
    QUERY = 3  # "VLM-Query": never moves the agent

    @property
    def label(self) -> str:
        return ("RotateLeft", "MoveForward", "RotateRight", "VLM-Query")[int(self)]



# --------------------------------------------------------------------------------------------
# What a scene returns
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Pose:
    """Agent pose on the floor plane: position in metres, heading ``yaw`` in radians.

    ``yaw = 0`` looks along +x; positive yaw turns left (counter-clockwise seen from above).
    """

    x: float
    y: float
    yaw: float

    def forward(self) -> tuple[float, float]:
        return math.cos(self.yaw), math.sin(self.yaw)


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of the agent's camera. ``fov_deg`` is the vertical field of view."""

    width: int
    height: int
    fov_deg: float
    height_m: float = 1.5  # camera height above the floor
    near: float = 0.05
    far: float = 10.0

    @property
    def fy(self) -> float:
        return (self.height / 2.0) / math.tan(math.radians(self.fov_deg) / 2.0)

    @property
    def fx(self) -> float:
        return self.fy  # square pixels

    @property
    def cx(self) -> float:
        return (self.width - 1) / 2.0

    @property
    def cy(self) -> float:
        return (self.height - 1) / 2.0

    def resized(self, width: int, height: int) -> CameraIntrinsics:
        """The same camera (field of view, height, clip planes) for a frame of another size:
        the one pinhole model every back-projection in semx uses."""
        return replace(self, width=width, height=height)


@dataclass(frozen=True)
class VisibleObject:
    """Ground truth about one object instance in view.

    ``bbox`` is ``(x0, y0, x1, y1)`` in pixels, inclusive-exclusive. ``pixels`` counts visible
    pixels in the segmentation mask; ``total_pixels`` is an estimate of the pixels it would cover
    if nothing occluded it (``pixels`` when unknown), so ``pixels / total_pixels`` measures
    occlusion. ``distance`` is the median depth of its visible pixels in metres.
    """

    instance_id: int
    label: str
    pixels: int
    distance: float
    bbox: tuple[int, int, int, int]
    total_pixels: int = 0
    truncated: bool = False  # touches the frame edge


@dataclass
class Frame:
    """Everything a scene returns after a reset or a step.

    * ``rgb``: uint8, H×W×3.
    * ``depth``: float32, H×W, metres along the optical axis (z-depth), ``far`` where empty.
    * ``seg``: int32, H×W; the instance id of each pixel, ``-1`` for structure/background.
    * ``objects``: ground truth of the instances in view.

    While the env has turned a scene's ``segmentation`` off (see :class:`Scene`), ``seg`` is all
    ``-1`` and ``objects`` is empty.
    """

    rgb: np.ndarray
    depth: np.ndarray
    seg: np.ndarray
    pose: Pose
    collided: bool = False
    objects: list[VisibleObject] = field(default_factory=list)
    scene_id: str = ""
    camera: CameraIntrinsics | None = None


@dataclass
class TopDownMap:
    """A top-down view of a loaded scene.

    Grids are indexed ``[row, col]`` with ``row = floor((y - origin[1]) / cell_size)`` and
    ``col = floor((x - origin[0]) / cell_size)``.

    * ``occupancy``: True where something blocks the agent's body centre (walls, furniture).
    * ``reachable``: True for free cells connected to the agent's start region; the denominator
      of the coverage metric.
    * ``objects``: ``(instance_id, label, x, y)`` of every labelled object.
    * ``outline``: the room's wall polygon as ``(x, y)`` vertices, for drawing.
    """

    occupancy: np.ndarray
    reachable: np.ndarray
    origin: tuple[float, float]
    cell_size: float
    objects: list[tuple[int, str, float, float]] = field(default_factory=list)
    outline: list[tuple[float, float]] = field(default_factory=list)

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        return (
            int(math.floor((y - self.origin[1]) / self.cell_size)),
            int(math.floor((x - self.origin[0]) / self.cell_size)),
        )

    def centre_of(self, row: int, col: int) -> tuple[float, float]:
        return (
            self.origin[0] + (col + 0.5) * self.cell_size,
            self.origin[1] + (row + 0.5) * self.cell_size,
        )


# --------------------------------------------------------------------------------------------
# What detectors and VLM backends return
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Detection:
    """One detected object. ``instance_id`` is ``-1`` when the detector cannot know it."""

    label: str
    confidence: float
    bbox: tuple[int, int, int, int]
    instance_id: int = -1


@dataclass
class VlmResult:
    """The outcome of one VLM query. ``ok`` is False for any failure; ``score`` is then None.

    Costs and tokens are those of the query as counted by the backend (0 when unknown or cached).
    """

    ok: bool
    score: float | None = None
    reason: str = ""
    error: str = ""  # a short failure class: "timeout", "http_429", "malformed", "range", ...
    latency_s: float = 0.0
    prompt_tokens: int = 0
    completion_tokens: int = 0
    cost_usd: float = 0.0
    retries: int = 0
    cached: bool = False


@dataclass(frozen=True)
class VlmRequest:
    """What a VLM backend is asked. ``frame`` carries privileged ground truth that only offline
    proxies (``scene-oracle``) may read; real backends use ``image`` and ``prompt`` alone."""

    image: np.ndarray
    prompt: str
    frame: Frame | None = None


# --------------------------------------------------------------------------------------------
# What a reward layer is shown
# --------------------------------------------------------------------------------------------


@dataclass
class StepContext:
    """The step a reward layer scores.

    ``detections`` is None when no detector ran this step; ``vlm`` is None unless this step was a
    query whose target is the VLM. ``query`` is True when the agent chose the fourth action.
    """

    frame: Frame
    action: Action
    t: int
    detections: list[Detection] | None = None
    vlm: VlmResult | None = None
    previous_action: Action | None = None

    @property
    def query(self) -> bool:
        return self.action == Action.QUERY


@dataclass(frozen=True)
class LayerOutput:
    """A layer's raw term for one step, and any metrics it wants logged."""

    value: float
    metrics: Mapping[str, float] = field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# The context every plugin factory receives
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PluginContext:
    """Run-level facts a plugin may need. Plugins must not keep global state.

    * ``seed``: an integer seed derived for this plugin instance alone.
    * ``camera``: the camera the env renders with.
    * ``run_dir``: the run folder when there is one (for caches, logs); None in tests.
    * ``extras``: anything else the host passes (kept open for third parties).
    """

    seed: int = 0
    camera: CameraIntrinsics | None = None
    run_dir: str | None = None
    extras: Mapping[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# The protocols
# --------------------------------------------------------------------------------------------


@runtime_checkable
class Scene(Protocol):
    """A simulator with a catalogue of scenes.

    Load a scene once with :meth:`load`, then :meth:`reset` the agent inside it as often as
    needed; rebuilding the world every episode is what leaks memory in pybullet.

    Optional hook: a scene with a writable boolean ``segmentation`` attribute lets the env turn
    the segmentation channel off while no detector or VLM can read it (a geometry-only
    phase). While it is False, frames may carry an all-``-1`` ``seg`` and no ``objects``; the
    built-in scenes then skip that channel in the renderer. A scene without the attribute
    always renders it.
    """

    Params: ClassVar[type[BaseModel]]

    #: the renderer actually in use, e.g. "tiny", "egl", "unity"
    renderer: str

    def scene_sets(self) -> Mapping[str, Sequence[str]]:
        """Named sets of scene ids; must include "train", "val", "test" and "all"."""
        ...

    def resolve(self, selector: str | Sequence[str]) -> list[str]:
        """Scene ids for a set name, a glob, an id, a comma-separated list of those, or a list.

        Raises :class:`semx.errors.SceneNotFoundError` naming close matches when nothing fits.
        """
        ...

    def object_classes(self) -> list[str]:
        """Every object class this simulator can show (a detector's vocabulary)."""
        ...

    def load(self, scene_id: str) -> None:
        """Build (or switch to) a scene. Cheap when ``scene_id`` is already loaded."""
        ...

    def reset(self, seed: int) -> Frame:
        """Place the agent at a random free pose drawn from ``seed`` and return its view."""
        ...

    def step(self, action: Action) -> Frame:
        """Apply a movement action (never ``QUERY``); a blocked move leaves the pose unchanged
        and returns ``collided=True``."""
        ...

    def top_down(self) -> TopDownMap:
        """The loaded scene's top-down map."""
        ...

    def close(self) -> None:
        ...


@runtime_checkable
class Detector(Protocol):
    """An object detector run on frames."""

    Params: ClassVar[type[BaseModel]]

    def set_vocabulary(self, classes: Sequence[str]) -> None:
        """The classes to detect (open-vocabulary detectors use them as text prompts)."""
        ...

    def reset(self, seed: int) -> None:
        """Start a new episode (reseeds any noise)."""
        ...

    def detect(self, frame: Frame) -> list[Detection]:
        ...


@runtime_checkable
class VlmBackend(Protocol):
    """A vision-language model that scores how desirable a view is to explore, in [-1, 1].

    ``query`` never raises for a failed call: it returns ``VlmResult(ok=False, error=...)``.
    """

    Params: ClassVar[type[BaseModel]]

    #: identify the backend and model in cache keys and logs
    backend_name: str
    model: str

    def reset(self, seed: int) -> None:
        """Start a new episode (stateless backends do nothing)."""
        ...

    def query(self, request: VlmRequest) -> VlmResult:
        ...

    def stats(self) -> Mapping[str, float]:
        """Running counters: queries, failures, retries, tokens, cost_usd, latency."""
        ...


@runtime_checkable
class RewardLayer(Protocol):
    """One term of the layered reward. Pure: its only memory is its own per-episode state."""

    Params: ClassVar[type[BaseModel]]

    #: what the layer needs the host to provide: any of "detections", "vlm"
    requires: ClassVar[frozenset[str]]

    def reset(self) -> None:
        """Clear per-episode state."""
        ...

    def score(self, step: StepContext) -> LayerOutput:
        ...


@runtime_checkable
class Baseline(Protocol):
    """A policy that needs no training, evaluated beside the agent's phases on the same poses.

    Built as ``factory(params, ctx)``: ``ctx.camera`` is the env's camera and ``ctx.extras``
    carries the env's motion and the coverage metric's radius (``step_size_m``,
    ``rotation_deg``, ``visibility_m``, ``max_steps``). Each episode the evaluator calls
    :meth:`reset` with the episode's seed, then the policy once per step with the observation
    and the env; a policy reads ``env.last_frame`` (depth, pose, camera, collisions). One that
    also reads the scene's ground truth (``env.scene.top_down()``) sets ``privileged = True``
    and is labelled privileged wherever it appears.
    """

    Params: ClassVar[type[BaseModel]]

    #: True for a reference that reads the scene's ground truth
    privileged: ClassVar[bool]

    #: the row label (the plugin name unless the spec names it otherwise)
    name: str

    def reset(self, seed: int) -> None:
        """Start an episode; a stochastic policy reseeds from ``seed``."""
        ...

    def __call__(self, obs: Any, env: Any) -> Action:
        ...


PROTOCOLS: dict[str, type] = {
    "scene": Scene,
    "reward_layer": RewardLayer,
    "detector": Detector,
    "vlm_backend": VlmBackend,
    "baseline": Baseline,
}

ENTRY_POINT_GROUPS: dict[str, str] = {
    "scene": "semx.scenes",
    "reward_layer": "semx.reward_layers",
    "detector": "semx.detectors",
    "vlm_backend": "semx.vlm_backends",
    "baseline": "semx.baselines",
}
