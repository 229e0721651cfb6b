"""Contract checks for plugin authors: the checks semx itself runs on its built-ins.

Each ``check_*`` function exercises one plugin through its protocol and raises
``AssertionError`` with a message naming what is wrong. Call them from your own tests::

    from semx.testing import check_reward_layer, make_step

    def test_my_layer_honours_the_contract():
        layer = MyLayer(MyLayer.Params(), PluginContext(seed=0))
        check_reward_layer(layer, [make_step(t=i) for i in range(5)])

They need nothing but semx itself: no trained agent, no GPU, no network.
"""

from __future__ import annotations

import math
from typing import Any, NoReturn, Sequence

import numpy as np

from semx.protocols import (
    Action,
    CameraIntrinsics,
    Detection,
    Frame,
    LayerOutput,
    PluginContext,
    Pose,
    StepContext,
    TopDownMap,
    VisibleObject,
    VlmRequest,
    VlmResult,
)
from semx.registry import protocol_problems

__all__ = [
    "check_baseline",
    "check_detector",
    "check_frame",
    "check_protocol",
    "check_reward_layer",
    "check_scene",
    "check_vlm_backend",
    "make_frame",
    "make_step",
    "plugin_context",
]


def _fail(what: str, message: str) -> NoReturn:
    raise AssertionError(f"{what}: {message}")


def check_protocol(kind: str, obj: Any) -> None:
    """``obj`` (a factory class or an instance) has every member the kind's protocol names."""
    problems = protocol_problems(kind, obj)
    if problems:
        _fail(f"{kind} {type(obj).__name__ if not isinstance(obj, type) else obj.__name__}", "; ".join(problems))


# --------------------------------------------------------------------------------------------
# Synthetic inputs
# --------------------------------------------------------------------------------------------


def make_frame(
    width: int = 64,
    height: int = 48,
    *,
    seed: int = 0,
    pose: Pose | None = None,
    collided: bool = False,
    objects: Sequence[tuple[int, str]] = ((1, "mug"), (2, "chair")),
) -> Frame:
    """A plausible Frame: textured RGB, a depth ramp, and one rectangle per object in the mask."""
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, size=(height, width, 3), dtype=np.uint8)
    depth = np.tile(np.linspace(1.0, 4.0, height, dtype=np.float32)[:, None], (1, width))
    seg = np.full((height, width), -1, dtype=np.int32)
    visible = []
    for k, (instance, label) in enumerate(objects):
        x0 = (k * width) // max(len(objects), 1)
        x1 = x0 + max(width // (2 * max(len(objects), 1)), 2)
        y0, y1 = height // 3, (2 * height) // 3
        seg[y0:y1, x0:x1] = instance
        pixels = int((y1 - y0) * (x1 - x0))
        visible.append(
            VisibleObject(instance, label, pixels, float(depth[y0:y1, x0:x1].mean()), (x0, y0, x1, y1), pixels)
        )
    return Frame(
        rgb=rgb,
        depth=depth,
        seg=seg,
        pose=pose or Pose(0.0, 0.0, 0.0),
        collided=collided,
        objects=visible,
        scene_id="synthetic",
        camera=CameraIntrinsics(width, height, 90.0),
    )


def make_step(
    t: int = 0,
    action: Action = Action.MOVE_FORWARD,
    *,
    frame: Frame | None = None,
    detections: list[Detection] | None = None,
    vlm: VlmResult | None = None,
    previous_action: Action | None = None,
    seed: int | None = None,
) -> StepContext:
    """A StepContext around :func:`make_frame` (a fresh random frame per ``t`` by default)."""
    return StepContext(
        frame=frame if frame is not None else make_frame(seed=t if seed is None else seed),
        action=action,
        t=t,
        detections=detections,
        vlm=vlm,
        previous_action=previous_action,
    )


# --------------------------------------------------------------------------------------------
# Checks
# --------------------------------------------------------------------------------------------


def check_frame(frame: Frame, width: int | None = None, height: int | None = None, what: str = "frame") -> None:
    """A Frame has the documented dtypes, shapes and value ranges."""
    if not isinstance(frame, Frame):
        _fail(what, f"expected a semx.protocols.Frame, got {type(frame).__name__}")
    h, w = frame.depth.shape if frame.depth.ndim == 2 else (None, None)
    if frame.rgb.dtype != np.uint8 or frame.rgb.ndim != 3 or frame.rgb.shape[2] != 3:
        _fail(what, f"rgb must be uint8 H×W×3, got {frame.rgb.dtype} {frame.rgb.shape}")
    if frame.depth.dtype != np.float32 or frame.depth.ndim != 2:
        _fail(what, f"depth must be float32 H×W, got {frame.depth.dtype} {frame.depth.shape}")
    if frame.seg.dtype != np.int32 or frame.seg.shape != frame.depth.shape:
        _fail(what, f"seg must be int32 with depth's shape, got {frame.seg.dtype} {frame.seg.shape}")
    if frame.rgb.shape[:2] != frame.depth.shape:
        _fail(what, f"rgb {frame.rgb.shape[:2]} and depth {frame.depth.shape} differ in size")
    if width is not None and (w != width or h != height):
        _fail(what, f"expected {width}×{height}, got {w}×{h}")
    if not np.isfinite(frame.depth).all() or (frame.depth < 0).any():
        _fail(what, "depth must be finite and ≥ 0 metres")
    if not isinstance(frame.pose, Pose) or not all(math.isfinite(v) for v in (frame.pose.x, frame.pose.y, frame.pose.yaw)):
        _fail(what, f"pose must be a finite semx.protocols.Pose, got {frame.pose!r}")
    if not isinstance(frame.collided, (bool, np.bool_)):
        _fail(what, f"collided must be a bool, got {type(frame.collided).__name__}")
    ids = set(np.unique(frame.seg).tolist()) - {-1}
    for obj in frame.objects:
        if not isinstance(obj, VisibleObject):
            _fail(what, f"objects must be VisibleObject, got {type(obj).__name__}")
        if obj.instance_id not in ids:
            _fail(what, f"object {obj.instance_id} ({obj.label}) is listed in view but not in the mask")
        if obj.pixels <= 0 or not obj.label:
            _fail(what, f"object {obj.instance_id} needs a label and > 0 visible pixels")


def check_scene(scene: Any, scene_id: str | None = None, steps: int = 6) -> None:  # noqa: C901 - a checklist: one check per protocol promise, in the order a plugin author reads
    """A Scene resolves its sets, loads, resets deterministically, moves and collides honestly."""
    check_protocol("scene", scene)
    sets = scene.scene_sets()
    for name in ("train", "val", "test", "all"):
        if name not in sets:
            _fail("scene", f"scene_sets() lacks the {name!r} set")
    all_ids = list(sets["all"])
    if not all_ids:
        _fail("scene", "the 'all' set is empty")
    if scene.resolve("all") != all_ids:
        _fail("scene", "resolve('all') differs from scene_sets()['all']")
    from semx.errors import SceneNotFoundError

    try:
        scene.resolve("no-such-scene-id-xyz")
    except SceneNotFoundError:
        pass
    else:
        _fail("scene", "resolve() of an unknown id must raise SceneNotFoundError")
    if not scene.object_classes():
        _fail("scene", "object_classes() is empty")
    sid = scene_id or all_ids[0]
    scene.load(sid)
    first = scene.reset(seed=123)
    check_frame(first, what=f"scene {sid} reset")
    again = scene.reset(seed=123)
    if (first.pose.x, first.pose.y, first.pose.yaw) != (again.pose.x, again.pose.y, again.pose.yaw):
        _fail("scene", "reset(seed) with the same seed must give the same start pose")
    if not np.array_equal(first.depth, again.depth):
        _fail("scene", "reset(seed) with the same seed must give the same view")
    pose = again.pose
    for i in range(steps):
        action = (Action.MOVE_FORWARD, Action.ROTATE_LEFT, Action.ROTATE_RIGHT)[i % 3]
        frame = scene.step(action)
        check_frame(frame, what=f"scene {sid} step {i}")
        if frame.collided and (frame.pose.x, frame.pose.y) != (pose.x, pose.y):
            _fail("scene", "a collided step must leave the position unchanged")
        if action != Action.MOVE_FORWARD and (frame.pose.x, frame.pose.y) != (pose.x, pose.y):
            _fail("scene", f"{action.label} must not change the position")
        pose = frame.pose
    top = scene.top_down()
    if not isinstance(top, TopDownMap):
        _fail("scene", f"top_down() must return a TopDownMap, got {type(top).__name__}")
    if top.occupancy.shape != top.reachable.shape or not top.reachable.any():
        _fail("scene", "top_down() needs same-shaped occupancy/reachable grids and some reachable cell")
    if not isinstance(getattr(scene, "renderer", None), str):
        _fail("scene", "scene.renderer must name the renderer in use")


def check_reward_layer(layer: Any, steps: Sequence[StepContext]) -> None:
    """A RewardLayer returns finite LayerOutputs and ``reset()`` really clears its episode state.

    Scores ``steps`` twice, with a reset between; both passes must agree term by term.
    """
    check_protocol("reward_layer", layer)
    requires = getattr(type(layer), "requires", None)
    if not isinstance(requires, frozenset) or not requires <= {"detections", "vlm"}:
        _fail("reward_layer", f"`requires` must be a frozenset within {{'detections','vlm'}}, got {requires!r}")
    passes = []
    for _ in range(2):
        layer.reset()
        values = []
        for step in steps:
            out = layer.score(step)
            if not isinstance(out, LayerOutput):
                _fail("reward_layer", f"score() must return LayerOutput, got {type(out).__name__}")
            if not math.isfinite(float(out.value)):
                _fail("reward_layer", f"score() returned a non-finite value {out.value!r} at t={step.t}")
            for key, value in out.metrics.items():
                if not isinstance(key, str) or not math.isfinite(float(value)):
                    _fail("reward_layer", f"metric {key!r}={value!r} must be a finite number under a str key")
            values.append(float(out.value))
        passes.append(values)
    if passes[0] != passes[1]:
        _fail("reward_layer", f"after reset() the same steps scored differently: {passes[0]} vs {passes[1]}")


def check_detector(detector: Any, frame: Frame | None = None, classes: Sequence[str] = ("mug", "chair")) -> None:
    """A Detector returns Detections with confidences in [0, 1] and boxes inside the frame."""
    check_protocol("detector", detector)
    frame = frame if frame is not None else make_frame()
    detector.set_vocabulary(list(classes))
    detector.reset(seed=0)
    first = detector.detect(frame)
    detector.reset(seed=0)
    second = detector.detect(frame)
    if not isinstance(first, list):
        _fail("detector", f"detect() must return a list, got {type(first).__name__}")
    h, w = frame.depth.shape
    for det in first:
        if not isinstance(det, Detection):
            _fail("detector", f"detect() must return Detection objects, got {type(det).__name__}")
        if not 0.0 <= det.confidence <= 1.0:
            _fail("detector", f"confidence {det.confidence} is outside [0, 1]")
        x0, y0, x1, y1 = det.bbox
        if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
            _fail("detector", f"bbox {det.bbox} is not inside the {w}×{h} frame")
    if first != second:
        _fail("detector", "the same seed and frame must give the same detections")


def check_vlm_backend(backend: Any, request: VlmRequest | None = None) -> VlmResult:
    """A VlmBackend answers with a VlmResult (a score in [-1, 1] or a counted failure), never an
    exception, and keeps numeric stats. Returns the result for further checks."""
    check_protocol("vlm_backend", backend)
    for attr in ("backend_name", "model"):
        if not isinstance(getattr(backend, attr, None), str):
            _fail("vlm_backend", f"`{attr}` must be a str")
    request = request or VlmRequest(image=make_frame().rgb, prompt="Rate this view.", frame=make_frame())
    backend.reset(seed=0)
    try:
        result = backend.query(request)
    except Exception as err:  # noqa: BLE001 - the contract is that query never raises
        _fail("vlm_backend", f"query() raised {type(err).__name__}: {err}")
    if not isinstance(result, VlmResult):
        _fail("vlm_backend", f"query() must return VlmResult, got {type(result).__name__}")
    if result.ok:
        if result.score is None or not -1.0 <= result.score <= 1.0:
            _fail("vlm_backend", f"an ok result needs a score in [-1, 1], got {result.score!r}")
    elif result.score is not None or not result.error:
        _fail("vlm_backend", "a failed result must have score None and a non-empty error")
    stats = backend.stats()
    for key, value in stats.items():
        if not isinstance(key, str) or not math.isfinite(float(value)):
            _fail("vlm_backend", f"stats() entry {key!r}={value!r} must be a finite number")
    return result


class _FrameEnv:
    """The least a baseline may read from an env: ``last_frame``, stepped by a scene."""

    def __init__(self, scene: Any):
        self.scene = scene
        self.last_frame: Frame | None = None


def check_baseline(policy: Any, scene: Any = None, scene_id: str | None = None, steps: int = 20) -> list[Action]:
    """A Baseline acts on ``env.last_frame`` alone with an :class:`Action` each step, and the
    same seed gives the same actions. With a ``scene`` (a built Scene plugin), the policy is
    run for ``steps`` steps in it twice; without one, on synthetic frames. Returns the actions."""
    check_protocol("baseline", policy)
    if not isinstance(getattr(policy, "name", None), str) or not policy.name:
        _fail("baseline", "`name` must be a non-empty str")
    if not isinstance(getattr(type(policy), "privileged", None), bool):
        _fail("baseline", "`privileged` must be a bool class attribute")

    def episode() -> list[Action]:
        env = _FrameEnv(scene)
        if scene is not None:
            scene.load(scene_id or scene.resolve("all")[0])
            env.last_frame = scene.reset(7)
        else:
            env.last_frame = make_frame()
        policy.reset(7)
        out = []
        for _ in range(steps):
            try:
                action = policy(None, env)
            except Exception as err:  # noqa: BLE001 - named below
                _fail("baseline", f"__call__ raised {type(err).__name__}: {err}")
            try:
                action = Action(int(action))
            except (TypeError, ValueError):
                _fail("baseline", f"__call__ returned {action!r}, not an Action")
            out.append(action)
            if scene is not None and action != Action.QUERY:
                env.last_frame = scene.step(action)
        return out

    first = episode()
    if episode() != first:
        _fail("baseline", "the same seed gave different actions")
    return first


def plugin_context(seed: int = 0, width: int = 64, height: int = 48) -> PluginContext:
    """A PluginContext for tests."""
    return PluginContext(seed=seed, camera=CameraIntrinsics(width, height, 90.0))
