"""Each reward layer's arithmetic against hand-computed cases, and the stack that combines them."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from tests.helpers.pb_scene import PbScene

from semx.errors import SemxError, SpecError
from semx.protocols import (
    Action, CameraIntrinsics, Detection, Frame, PluginContext, Pose, StepContext, VlmResult,
)
from semx.registry import Registry, protocol_problems
from semx.rewards import RewardStack
from semx.rewards.accuracy import AccuracyLayer
from semx.rewards.geometric import GeometricLayer, PixelNovelty, VoxelNovelty, back_project
from semx.rewards.objects import ObjectsLayer
from semx.rewards.semantic import SemanticLayer, discretise

CAM = CameraIntrinsics(320, 240, 90.0, height_m=1.0)


def frame(rgb=None, depth=None, pose=Pose(0, 0, 0), collided=False, camera=CAM, h=240, w=320):
    rgb = np.zeros((h, w, 3), np.uint8) if rgb is None else rgb
    depth = np.full(rgb.shape[:2], 2.0, np.float32) if depth is None else depth
    return Frame(rgb=rgb, depth=depth, seg=-np.ones(rgb.shape[:2], np.int32), pose=pose,
                 collided=collided, camera=camera)


def step(f=None, action=Action.MOVE_FORWARD, t=0, **kw):
    return StepContext(frame=f or frame(), action=action, t=t, **kw)


def squares_image(offset=0):
    """Black image with white squares: corners that every detector finds, deterministically."""
    img = np.zeros((240, 320, 3), np.uint8)
    for i in range(4):
        for j in range(3):
            x, y = 30 + 70 * i + offset, 30 + 70 * j
            cv2.rectangle(img, (x, y), (x + 30, y + 30), (255, 255, 255), -1)
    return cv2.GaussianBlur(img, (5, 5), 0)  # soft edges, as a camera gives


# --- geometric ---------------------------------------------------------------------------------


def test_pixel_novelty_counts_a_keypoint_seen_twice_once():
    fm = PixelNovelty()
    # (1,1) and (1.2,0.8) round to the same pixel: one unique keypoint; (2,3) is another.
    assert fm.update(np.array([[1, 1], [1.2, 0.8], [2, 3]]), (5, 6)) == 2
    assert fm.update(np.array([[2, 3], [4, 4]]), (5, 6)) == 1  # (2,3) seen before
    assert fm.update(np.array([[2, 3], [4, 4], [1, 1]]), (5, 6)) == 0
    assert fm.marked == 3 and fm.feature_map[3, 2] and fm.feature_map[4, 4]
    with pytest.raises(SemxError, match="frame size"):
        fm.update(np.array([[0, 0]]), (6, 6))
    fm.reset()
    assert fm.update(np.array([[2, 3]]), (6, 6)) == 1


@pytest.mark.parametrize("detector", ["orb", "fast", "gftt", "sift"])
def test_geometric_layer_same_frame_twice_pays_once(detector):
    layer = GeometricLayer(GeometricLayer.Params(detector=detector, max_features=200), PluginContext())
    f = frame(squares_image())
    first = layer.score(step(f))
    n_new = first.metrics["new"]
    assert n_new > 0 and first.value == pytest.approx(n_new / 200)
    assert first.metrics["new"] <= first.metrics["keypoints"]
    second = layer.score(step(f, t=1))
    assert second.value == 0.0 and second.metrics["new"] == 0 and second.metrics["total"] == n_new
    layer.reset()
    assert layer.score(step(f)).metrics["new"] == n_new


def test_geometric_normalizer():
    layer = GeometricLayer(GeometricLayer.Params(normalizer=10.0), PluginContext())
    out = layer.score(step(frame(squares_image())))
    assert out.value == pytest.approx(out.metrics["new"] / 10.0)


def test_back_projection_follows_the_pose_convention():
    cam = CameraIntrinsics(5, 5, 90.0, height_m=1.5)  # f = 2.5, centre (2, 2)
    depth = np.full((5, 5), 2.0, np.float32)
    centre = np.array([[2.0, 2.0]])
    # yaw 0 looks along +x; the centre pixel at depth 2 is 2 m ahead at camera height.
    assert back_project(centre, depth, cam, Pose(0, 0, 0), 10) == pytest.approx(np.array([[2.0, 0.0, 1.5]]))
    # positive yaw turns left: yaw = 90 degrees looks along +y.
    assert back_project(centre, depth, cam, Pose(1, 2, math.pi / 2), 10) == pytest.approx(np.array([[1.0, 4.0, 1.5]]))
    # a pixel right of centre lies to the right (-y when looking along +x), a pixel below lies lower.
    right_low = back_project(np.array([[4.0, 4.0]]), depth, cam, Pose(0, 0, 0), 10)
    assert right_low == pytest.approx(np.array([[2.0, -1.6, 1.5 - 1.6]]))
    # depth at/after far or max_depth is empty space: dropped.
    far = np.full((5, 5), cam.far, np.float32)
    assert back_project(centre, far, cam, Pose(0, 0, 0), 100).shape == (0, 3)
    assert back_project(centre, depth, cam, Pose(0, 0, 0), 1.0).shape == (0, 3)


def test_same_world_point_from_two_headings_is_one_voxel_but_two_pixels():
    """Turning in place: the point (3.1, 0.1, 1.1) is re-imaged at a new pixel after a 20° left turn."""
    cam = CameraIntrinsics(321, 241, 60.0, height_m=1.1)  # the point (3.1, 0.1, 1.1) is inside a voxel
    f = (241 / 2) / math.tan(math.radians(30))
    depth = np.full((241, 321), 3.0, np.float32)
    pixels, voxels = PixelNovelty(), VoxelNovelty(0.25)
    yaw = math.radians(20)
    # seen from yaw 0 at the image centre; from yaw 20° it lies right of centre, at z-depth 3cos20
    u = 160 + f * (3 * math.sin(yaw)) / (3 * math.cos(yaw))
    depth2 = np.full((241, 321), 3.0 * math.cos(yaw), np.float32)
    p1 = back_project(np.array([[160.0, 120.0]]), depth, cam, Pose(0.1, 0.1, 0), 10)
    p2 = back_project(np.array([[u, 120.0]]), depth2, cam, Pose(0.1, 0.1, yaw), 10)
    assert p1 == pytest.approx(np.array([[3.1, 0.1, 1.1]]))
    assert p2 == pytest.approx(p1, abs=0.01)
    assert pixels.update(np.array([[160.0, 120.0]]), (241, 321)) == 1
    assert pixels.update(np.array([[u, 120.0]]), (241, 321)) == 1  # pixel mode: "new"
    assert voxels.update(p1) == 1
    assert voxels.update(p2) == 0  # world mode: already seen


@pytest.fixture(scope="module")
def pillar_room():
    scene = PbScene()
    rng = np.random.default_rng(0)
    for i in range(16):
        a, r = 2 * math.pi * i / 16, 2.5 + rng.random()
        scene.add_box("", (r * math.cos(a), r * math.sin(a), 0.3 + rng.random()),
                      (0.2, 0.2, 0.3 + 0.5 * rng.random()), tuple(rng.random(3)) + (1.0,))
    yield scene
    scene.close()


def test_turning_in_place_pays_in_pixel_mode_not_in_world_mode(pillar_room):
    """Six full turns in place (30° steps, each turn offset by 5° more) in a real rendered room."""
    cam = CameraIntrinsics(320, 240, 90.0, height_m=1.0)
    offsets = (0, 10, 20, 5, 15, 25)
    frames = [[pillar_room.render(Pose(0, 0, math.radians(30 * k + off)), cam) for k in range(12)] for off in offsets]
    per_turn = {}
    for mode in ("pixel", "world"):
        layer = GeometricLayer(GeometricLayer.Params(mode=mode, max_depth_m=6.0), PluginContext(camera=cam))
        per_turn[mode] = [sum(layer.score(step(f, Action.ROTATE_LEFT)).value for f in turn) for turn in frames]
    pixel, world = np.array(per_turn["pixel"]), np.array(per_turn["world"])
    assert pixel[0] > 0 and world[0] > 0  # the first turn shows new things in both modes
    # Later turns re-image the same surfaces: pixel mode keeps paying a third of the first turn,
    # world mode almost nothing.
    assert (pixel[3:] / pixel[0]).min() > 0.25
    assert (world[3:] / world[0]).max() < 0.2
    assert pixel[3:].sum() > 3 * world[3:].sum()


def test_world_mode_needs_a_camera():
    layer = GeometricLayer(GeometricLayer.Params(mode="world"), PluginContext())
    with pytest.raises(SemxError, match="geometric.*camera"):
        layer.score(step(frame(squares_image(), camera=None)))


# --- objects -----------------------------------------------------------------------------------


def det(label, conf=0.9):
    return Detection(label, conf, (0, 0, 10, 10))


def test_objects_cap_and_memory():
    layer = ObjectsLayer(ObjectsLayer.Params(n_max=3, min_confidence=0.25), PluginContext())
    five = [det("chair"), det("chair"), det("table"), det("lamp"), det("sofa"), det("bed")]
    out = layer.score(step(detections=five))
    assert out.value == 3.0 and out.metrics["new_classes"] == 5  # min(5, 3)
    assert layer.score(step(detections=[det("chair"), det("tv")])).value == 1.0  # only tv is new
    assert layer.score(step(detections=[det("chair"), det("sofa")])).value == 0.0  # seen again: nothing
    assert layer.score(step(detections=[det("plant", 0.2)])).value == 0.0  # below min_confidence
    assert layer.score(step(detections=None)).value == 0.0  # no detector ran
    assert layer.score(step(detections=[det("plant", 0.3)])).value == 1.0
    layer.reset()
    assert layer.score(step(detections=[det("chair")])).value == 1.0


# --- accuracy ----------------------------------------------------------------------------------


def test_accuracy_new_mode_pays_confidence_of_new_classes():
    layer = AccuracyLayer(AccuracyLayer.Params(n_max=2), PluginContext())
    # chair's best is 0.8; table 0.5; lamp below min_confidence
    assert layer.score(step(detections=[det("chair", 0.8), det("chair", 0.6), det("table", 0.5), det("lamp", 0.1)])).value == pytest.approx(1.3)
    assert layer.score(step(detections=[det("chair", 0.95), det("tv", 0.4)])).value == pytest.approx(0.4)
    # cap: three new classes, the two most confident pay
    assert layer.score(step(detections=[det("a", 0.3), det("b", 0.9), det("c", 0.7)])).value == pytest.approx(1.6)
    assert layer.score(step(detections=None)).value == 0.0


def test_accuracy_improvement_mode_pays_gains_only():
    layer = AccuracyLayer(AccuracyLayer.Params(mode="improvement"), PluginContext())
    assert layer.score(step(detections=[det("chair", 0.5)])).value == pytest.approx(0.5)
    assert layer.score(step(detections=[det("chair", 0.8)])).value == pytest.approx(0.3)
    assert layer.score(step(detections=[det("chair", 0.7)])).value == 0.0
    layer.reset()
    assert layer.score(step(detections=[det("chair", 0.7)])).value == pytest.approx(0.7)


# --- semantic ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "sc, level",
    [(-1.0, -1.0), (-0.31, -1.0), (-0.3, 0.0), (0.0, 0.0), (0.29, 0.0), (0.3, 1.0), (0.99, 1.0), (1.0, 1.0)],
)
def test_eq4_thresholds(sc, level):
    assert discretise(sc) == level
    layer = SemanticLayer(SemanticLayer.Params(), PluginContext())
    out = layer.score(step(action=Action.QUERY, vlm=VlmResult(ok=True, score=sc), previous_action=Action.MOVE_FORWARD))
    assert out.value == level and out.metrics["level"] == level


def q(score=None, ok=True, prev=None):
    vlm = VlmResult(ok=ok, score=score if ok else None, error="" if ok else "timeout")
    return step(action=Action.QUERY, vlm=vlm, previous_action=prev)


def test_consecutive_query_penalty_and_failures():
    layer = SemanticLayer(SemanticLayer.Params(consecutive_penalty=0.5, repeats="pay"), PluginContext())
    assert layer.score(q(0.8, prev=Action.ROTATE_LEFT)).value == 1.0
    assert layer.score(q(0.8, prev=Action.QUERY)).value == pytest.approx(0.5)  # +1 - 0.5
    assert layer.score(q(-0.9, prev=Action.QUERY)).value == pytest.approx(-1.5)
    assert layer.score(q(0.1, prev=Action.QUERY)).value == pytest.approx(-0.5)
    failed = layer.score(q(ok=False, prev=Action.MOVE_FORWARD))
    assert failed.value == 0.0 and failed.metrics["failed"] == 1.0 and failed.metrics["episode_failed"] == 1
    assert layer.score(q(ok=False, prev=Action.QUERY)).value == pytest.approx(-0.5)
    # a non-query step earns 0, even if a VLM result is attached
    move = layer.score(step(action=Action.MOVE_FORWARD, vlm=VlmResult(ok=True, score=1.0)))
    assert move.value == 0.0 and move.metrics["query"] == 0.0


def test_consecutive_uses_own_memory_without_previous_action():
    layer = SemanticLayer(SemanticLayer.Params(consecutive_penalty=0.25, query_cost=0.1, repeats="pay"), PluginContext())
    assert layer.score(q(0.5)).value == pytest.approx(0.9)  # first step: no previous query
    assert layer.score(q(0.5)).value == pytest.approx(1 - 0.25 - 0.1)
    layer.score(step(action=Action.ROTATE_RIGHT))
    assert layer.score(q(0.5)).value == pytest.approx(0.9)
    layer.reset()
    assert layer.score(q(0.5)).value == pytest.approx(0.9)
    # a query without VLM result (query target: detector/none): no level, not a failure
    out = layer.score(step(action=Action.QUERY, previous_action=Action.QUERY))
    assert out.value == pytest.approx(-0.35) and out.metrics["failed"] == 0.0


def test_paid_queries_per_episode_are_capped_and_the_cap_resets():
    layer = SemanticLayer(SemanticLayer.Params(paid_per_episode=2, repeats="pay"), PluginContext())
    prev = Action.MOVE_FORWARD
    assert [layer.score(q(0.9, prev=prev)).value for _ in range(2)] == [1.0, 1.0]
    third = layer.score(q(0.9, prev=prev))
    assert third.value == 0.0 and third.metrics["capped"] == 1.0
    assert layer.score(q(-0.9, prev=prev)).value == -1.0  # a bad view still costs past the cap
    layer.reset()
    assert layer.score(q(0.9, prev=prev)).value == 1.0
    uncapped = SemanticLayer(SemanticLayer.Params(repeats="pay"), PluginContext())
    assert [uncapped.score(q(0.9, prev=prev)).value for _ in range(4)] == [1.0] * 4


def test_semantic_params_are_checked():
    with pytest.raises(ValueError, match="low"):
        SemanticLayer.Params(low=0.5, high=0.1)


# --- the stack ---------------------------------------------------------------------------------


def test_stack_collision_override_and_per_term_info():
    layers = {
        "geometric": GeometricLayer(GeometricLayer.Params(normalizer=100.0), PluginContext()),
        "objects": ObjectsLayer(ObjectsLayer.Params(n_max=2), PluginContext()),
        "semantic": SemanticLayer(SemanticLayer.Params(), PluginContext()),
    }
    stack = RewardStack(layers, {"geometric": 0.25, "objects": 0.75, "semantic": 2.0}, collision_penalty=-1.0)
    img = squares_image()
    s0 = step(frame(img), Action.QUERY, detections=[det("chair"), det("table"), det("lamp")],
              vlm=VlmResult(ok=True, score=0.5))
    reward, terms, metrics = stack.score(s0)
    g = terms["geometric"]
    assert g > 0 and terms["objects"] == 2.0 and terms["semantic"] == 1.0
    assert reward == pytest.approx(0.25 * g + 0.75 * 2.0 + 2.0 * 1.0)
    assert metrics["objects/new_classes"] == 3 and "geometric/keypoints" in metrics
    # a collision pays R_C whatever the terms, but every layer still scored (memory updated)
    s1 = step(frame(squares_image(offset=5), collided=True), Action.MOVE_FORWARD, detections=[det("sofa")],
              previous_action=Action.QUERY)
    reward, terms, _ = stack.score(s1)
    assert reward == -1.0 and terms["objects"] == 1.0 and terms["geometric"] > 0
    _, terms, _ = stack.score(step(frame(squares_image(offset=5)), detections=[det("sofa")]))
    assert terms["objects"] == 0.0 and terms["geometric"] == 0.0
    stack.set_weights({"geometric": 1.0})
    assert stack.requires == frozenset()
    stack.set_weights({"semantic": 1.0, "objects": 1.0})
    assert stack.requires == {"vlm", "detections"}


def test_layers_load_through_the_registry_with_strict_params():
    reg = Registry()
    for name in ("geometric", "objects", "semantic", "accuracy"):
        layer = reg.create("reward_layer", name, {}, PluginContext())
        assert protocol_problems("reward_layer", layer) == []
        for field in type(layer).Params.model_fields.values():
            assert field.description
    with pytest.raises(SpecError, match="n_max.*objects"):
        reg.create("reward_layer", "objects", {"n_max": 0})
    with pytest.raises(SpecError, match="mode"):
        reg.create("reward_layer", "geometric", {"mode": "voxel"})
    with pytest.raises(SpecError, match="penalty.*unknown field"):
        reg.create("reward_layer", "semantic", {"penalty": 1})
