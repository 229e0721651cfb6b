"""Keypoints and the oracle-seg detector on a real rendered pybullet scene."""

from __future__ import annotations


import numpy as np
import pytest

from tests.helpers.pb_scene import PbScene

from semx.errors import SemxError, SpecError
from semx.perception.keypoints import KeypointExtractor
from semx.perception.oracle import OracleSegDetector
from semx.protocols import CameraIntrinsics, PluginContext, Pose, VisibleObject
from semx.registry import Registry, protocol_problems

CAM = CameraIntrinsics(320, 240, 60.0, height_m=1.0)


@pytest.fixture(scope="module")
def scene():
    s = PbScene()
    s.chair = s.add_box("chair", (3.0, 0.0, 0.5), (0.3, 0.3, 0.5), (0.2, 0.6, 0.2, 1.0))
    s.occluder = s.add_box("", (100.0, 100.0, 0.5), (0.05, 0.2, 0.6), (0.5, 0.5, 0.5, 1.0))
    yield s
    s.close()


def chair_view(scene, x=3.0, occluder_y=None):
    scene.move(scene.chair, (x, 0.0, 0.5))
    scene.move(scene.occluder, (100.0, 100.0, 0.5) if occluder_y is None else (1.5, occluder_y, 0.5))
    frame = scene.render(Pose(0, 0, 0), CAM, occlusion=True)
    (chair,) = [o for o in frame.objects if o.label == "chair"]
    return frame, chair


def confidences(detector, frame, n=200, label="chair"):
    """Mean confidence and detection rate of ``label`` over n independent noise draws."""
    confs = []
    for _ in range(n):
        found = [d.confidence for d in detector.detect(frame) if d.label == label]
        confs.append(found[0] if found else 0.0)
    confs = np.array(confs)
    return confs.mean(), (confs > 0).mean()


@pytest.mark.parametrize("method", ["orb", "fast", "gftt", "sift"])
def test_keypoints_on_a_rendered_frame(scene, method):
    frame, _ = chair_view(scene)
    pts = KeypointExtractor(method, max_features=50)(frame.rgb)
    assert pts.shape[1] == 2 and 0 < len(pts) <= 50
    assert (pts[:, 0] >= 0).all() and (pts[:, 0] < 320).all() and (pts[:, 1] < 240).all()
    assert np.array_equal(pts, KeypointExtractor(method, max_features=50)(frame.rgb))  # deterministic


def test_keypoint_errors():
    with pytest.raises(SemxError, match="akaze"):
        KeypointExtractor("akaze")
    with pytest.raises(SemxError, match="shape"):
        KeypointExtractor()(np.zeros((2, 2, 2, 2), np.uint8))


def test_oracle_confidence_falls_with_distance(scene):
    det = OracleSegDetector(OracleSegDetector.Params(), PluginContext(seed=1))
    clean, mean, rate = [], [], []
    for x in (3.0, 4.5, 6.0, 7.5):
        frame, chair = chair_view(scene, x=x)
        assert not chair.truncated
        clean.append(det.clean_confidence(chair, frame.rgb.shape[:2]))
        m, r = confidences(det, frame)
        mean.append(m)
        rate.append(r)
    assert all(a > b for a, b in zip(clean, clean[1:])), clean
    assert all(a > b for a, b in zip(mean, mean[1:])), mean
    assert rate[0] == 1.0 and rate[-1] < rate[0]  # far objects are sometimes missed


def test_oracle_confidence_falls_with_occlusion(scene):
    det = OracleSegDetector(OracleSegDetector.Params(), PluginContext(seed=2))
    clean, mean, visible = [], [], []
    for occluder_y in (None, 0.3, 0.2, 0.1):  # the occluder slides in front of the chair
        frame, chair = chair_view(scene, x=3.0, occluder_y=occluder_y)
        visible.append(chair.pixels / chair.total_pixels)
        clean.append(det.clean_confidence(chair, frame.rgb.shape[:2]))
        mean.append(confidences(det, frame)[0])
    assert visible[0] == 1.0 and all(a > b for a, b in zip(visible, visible[1:])), visible
    assert all(a > b for a, b in zip(clean, clean[1:])), clean
    assert all(a > b for a, b in zip(mean, mean[1:])), mean


def test_oracle_statistics_look_like_a_detector(scene):
    det = OracleSegDetector(OracleSegDetector.Params(), PluginContext(seed=3))
    frame, chair = chair_view(scene, x=4.5)
    found = [d for _ in range(100) for d in det.detect(frame)]
    confs = np.array([d.confidence for d in found])
    assert confs.max() < 1.0 and confs.std() > 0.01
    d0 = found[0]
    assert d0.label == "chair" and d0.instance_id == scene.chair and d0.bbox == chair.bbox


def test_oracle_noise_is_seeded(scene):
    frame, _ = chair_view(scene, x=4.5)
    a = OracleSegDetector(OracleSegDetector.Params(), PluginContext(seed=5))
    b = OracleSegDetector(OracleSegDetector.Params(), PluginContext(seed=5))
    c = OracleSegDetector(OracleSegDetector.Params(), PluginContext(seed=6))
    run = lambda d: [x.confidence for _ in range(5) for x in d.detect(frame)]  # noqa: E731
    first = run(a)
    assert first == run(b) and first != run(c)
    a.reset(5)
    assert run(a) == first


def test_oracle_min_size_range_and_vocabulary():
    det = OracleSegDetector(OracleSegDetector.Params(noise_std=0.0, min_pixels=50, max_distance_m=5.0), PluginContext())
    from semx.protocols import Frame

    objs = [
        VisibleObject(1, "chair", 5000, 2.0, (10, 10, 90, 90)),
        VisibleObject(2, "cup", 40, 2.0, (100, 100, 106, 106)),  # too small
        VisibleObject(3, "sofa", 5000, 6.0, (150, 20, 230, 100)),  # too far
        VisibleObject(4, "table", 5000, 2.0, (0, 120, 80, 200)),  # truncated at the left edge
    ]
    frame = Frame(rgb=np.zeros((240, 320, 3), np.uint8), depth=np.ones((240, 320), np.float32),
                  seg=-np.ones((240, 320), np.int32), pose=Pose(0, 0, 0), objects=objs)
    found = {d.label: d.confidence for d in det.detect(frame)}
    assert set(found) == {"chair", "table"}
    assert found["table"] == pytest.approx(0.8 * found["chair"])  # truncation_factor
    det.set_vocabulary(["table", "lamp"])
    assert [d.label for d in det.detect(frame)] == ["table"]
    det.set_vocabulary([])
    assert len(det.detect(frame)) == 2


def test_oracle_through_the_registry():
    reg = Registry()
    det = reg.create("detector", "oracle-seg", {"noise_std": 0.1}, PluginContext(seed=1))
    assert protocol_problems("detector", det) == []
    with pytest.raises(SpecError, match="noise_std"):
        reg.create("detector", "oracle-seg", {"noise_std": -1})


def test_oracle_confidence_falls_with_distance_in_a_rooms_scene():
    """The agent backs away from kitchen-01's fridge in the built-in ``rooms`` scene, facing it."""
    import math

    cam = CameraIntrinsics(128, 96, 90.0, height_m=1.5)
    scene = Registry().create("scene", "rooms", {"renderer": "tiny"}, PluginContext(camera=cam))
    try:
        scene.load("kitchen-01")
        (fridge,) = [o for o in scene.layout.objects if o.label == "fridge"]
        reach = scene.top_down()
        det = OracleSegDetector(OracleSegDetector.Params(), PluginContext(seed=4))
        heading = math.radians(22.5)  # a clear line of sight out into the room
        seen = []
        for d in (2.0, 2.5, 3.0, 3.5, 4.0, 4.5):
            x, y = fridge.x + d * math.cos(heading), fridge.y + d * math.sin(heading)
            assert reach.reachable[reach.cell_of(x, y)]
            frame = scene.set_pose(Pose(x, y, math.atan2(fridge.y - y, fridge.x - x)))
            (obj,) = [o for o in frame.objects if o.instance_id == fridge.instance_id]
            assert not obj.truncated and obj.label == "fridge"
            seen.append((obj.distance, obj.pixels, det.clean_confidence(obj, frame.rgb.shape[:2]),
                         confidences(det, frame, n=300, label="fridge")[0]))
        dist, pixels, clean, mean = (list(col) for col in zip(*seen))
        assert all(a < b for a, b in zip(dist, dist[1:])), dist  # median depth grows as it backs away
        assert all(a > b for a, b in zip(pixels, pixels[1:])), pixels
        assert all(a > b for a, b in zip(clean, clean[1:])), clean
        assert all(a > b for a, b in zip(mean, mean[1:])), mean  # over noise samples too
        assert mean[0] > 0.75 and mean[-1] < 0.5
    finally:
        scene.close()
