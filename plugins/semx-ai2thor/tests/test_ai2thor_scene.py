"""The ai2thor scene plugin against a stand-in controller (the Unity build cannot run here).

The stand-in speaks the parts of ai2thor's Controller API the plugin uses (step with
GetReachablePositions / Teleport / MoveAhead / RotateLeft / RotateRight, reset, stop; events
with metadata, frame, depth_frame, instance_masks), on a 2 m × 1.5 m grid of reachable cells.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from semx_ai2thor.scene import SCENE_SETS, Ai2ThorScene, semx_yaw, unity_rotation  # noqa: E402

from semx.errors import SceneNotFoundError  # noqa: E402
from semx.protocols import Action, CameraIntrinsics, PluginContext  # noqa: E402
from semx.registry import protocol_problems  # noqa: E402

GRID = 0.25


class StandInController:
    def __init__(self, **kwargs):
        self.kwargs = kwargs
        self.scene = kwargs["scene"]
        self.w, self.h = kwargs["width"], kwargs["height"]
        self.calls: list[dict] = []
        self.pos = {"x": 0.0, "y": 0.9, "z": 0.0}
        self.rot = 0.0
        self.stopped = False
        self.cells = {(round(i * GRID, 2), round(j * GRID, 2)) for i in range(9) for j in range(7)}
        self.objects = [
            {"objectId": "Mug|+1.00|+0.90|+2.00", "objectType": "Mug", "position": {"x": 1.0, "y": 0.9, "z": 2.0}},
            {"objectId": "Fridge|-1.00|+0.00|+0.50", "objectType": "Fridge", "position": {"x": -1.0, "y": 0.0, "z": 0.5}},
        ]

    def reset(self, scene):
        self.scene = scene
        self.calls.append({"action": "reset", "scene": scene})

    def stop(self):
        self.stopped = True

    def step(self, action, **kw):
        self.calls.append({"action": action, **kw})
        ok, ret = True, None
        if action == "GetReachablePositions":
            ret = [{"x": x, "y": 0.9, "z": z} for x, z in sorted(self.cells)]
        elif action == "Teleport":
            self.pos = dict(kw["position"])
            self.rot = kw["rotation"]["y"]
        elif action == "MoveAhead":
            r = math.radians(self.rot)
            nx = round(self.pos["x"] + kw["moveMagnitude"] * math.sin(r), 6)
            nz = round(self.pos["z"] + kw["moveMagnitude"] * math.cos(r), 6)
            ok = any(abs(nx - x) < 0.13 and abs(nz - z) < 0.13 for x, z in self.cells)
            if ok:
                self.pos = {"x": nx, "y": 0.9, "z": nz}
        elif action in ("RotateLeft", "RotateRight"):
            self.rot = (self.rot + (-1 if action == "RotateLeft" else 1) * kw["degrees"]) % 360
        return self._event(ok, ret)

    def _event(self, ok, ret):
        frame = np.full((self.h, self.w, 3), 90, dtype=np.uint8)
        depth = np.full((self.h, self.w), 3.0, dtype=np.float32)
        mug = np.zeros((self.h, self.w), dtype=bool)
        mug[self.h // 2 : self.h // 2 + 4, 2:8] = True
        depth[mug] = 1.25
        return SimpleNamespace(
            frame=frame, depth_frame=depth, instance_masks={"Mug|+1.00|+0.90|+2.00": mug},
            metadata={"lastActionSuccess": ok, "actionReturn": ret, "errorMessage": "" if ok else "blocked",
                      "agent": {"position": dict(self.pos), "rotation": {"x": 0.0, "y": self.rot, "z": 0.0}},
                      "objects": self.objects},
        )


@pytest.fixture
def scene():
    made = []

    def factory(**kwargs):
        made.append(StandInController(**kwargs))
        return made[-1]

    ctx = PluginContext(camera=CameraIntrinsics(32, 24, 90.0),
                        extras={"ai2thor_controller_factory": factory, "step_size_m": 0.25, "rotation_deg": 30.0})
    s = Ai2ThorScene(Ai2ThorScene.Params(), ctx)
    s.made = made
    yield s
    s.close()


def test_honours_the_scene_protocol(scene):
    assert protocol_problems("scene", Ai2ThorScene) == []
    assert protocol_problems("scene", scene) == []
    assert scene.renderer == "unity"


def test_the_120_floorplans_and_sets(scene):
    assert len(SCENE_SETS["all"]) == 120 and len(SCENE_SETS["test"]) == 32
    assert scene.resolve("FloorPlan2?") == [f"FloorPlan{i}" for i in range(20, 30)]
    assert scene.resolve("bathroom")[0] == "FloorPlan401"
    with pytest.raises(SceneNotFoundError, match="did you mean"):
        scene.resolve("FloorPlan1000")


def test_resolve_is_semx_shared_selector_logic(scene):
    from semx.scenes.base import resolve_selector

    for selector in ("train", "FloorPlan2?, kitchen", ["val", "FloorPlan1,FloorPlan401"], "FloorPlan[12]"):
        assert scene.resolve(selector) == resolve_selector(selector, SCENE_SETS)
    with pytest.raises(SceneNotFoundError) as info:
        scene.resolve("FloorPlan1000")
    msg = str(info.value)
    assert "sets: train, val, test, all, kitchen" in msg and msg.endswith("ids look like 'FloorPlan1', 'FloorPlan201'")
    with pytest.raises(SceneNotFoundError, match="matches no scene; sets: train"):
        scene.resolve("Kitchen*")
    with pytest.raises(SceneNotFoundError, match="must be strings"):
        scene.resolve(["train", 7])
    with pytest.raises(SceneNotFoundError, match="empty scene selector"):
        scene.resolve(" , ")


def test_controller_built_from_camera_and_motion(scene):
    scene.load("FloorPlan7")
    kw = scene.made[0].kwargs
    assert (kw["width"], kw["height"], kw["fieldOfView"]) == (32, 24, 90.0)
    assert kw["renderDepthImage"] and kw["renderInstanceSegmentation"] and kw["rotateStepDegrees"] == 30.0
    scene.load("FloorPlan201")
    assert len(scene.made) == 1 and scene.made[0].calls[-2] == {"action": "reset", "scene": "FloorPlan201"}


def test_reset_teleports_to_a_reachable_position_from_the_seed(scene):
    scene.load("FloorPlan1")
    a = scene.reset(5).pose
    b = scene.reset(5).pose
    c = scene.reset(6).pose
    assert a == b and a != c
    cells = scene.made[0].cells
    assert (round(a.x, 2), round(a.y, 2)) in cells


def test_frame_maps_masks_depth_and_metadata(scene):
    scene.load("FloorPlan1")
    f = scene.reset(0)
    assert f.rgb.shape == (24, 32, 3) and f.depth.dtype == np.float32 and f.seg.dtype == np.int32
    mug_id = scene._ids["Mug|+1.00|+0.90|+2.00"]
    assert (f.seg == mug_id).sum() == 24 and (f.seg == -1).sum() == 24 * 32 - 24
    (obj,) = f.objects
    assert obj.label == "Mug" and obj.pixels == 24 and obj.distance == pytest.approx(1.25)
    assert obj.bbox == (2, 12, 8, 16) and obj.truncated is False


def test_blocked_move_is_a_collision_with_unchanged_pose(scene):
    scene.load("FloorPlan1")
    scene.reset(0)
    ctl = scene.made[0]
    ctl.pos, ctl.rot = {"x": 2.0, "y": 0.9, "z": 1.0}, 90.0  # east edge, facing +x
    scene._event = ctl._event(True, None)
    f = scene.step(Action.MOVE_FORWARD)
    assert f.collided and (f.pose.x, f.pose.y) == (2.0, 1.0)
    ctl.rot = 270.0  # facing -x: free
    f = scene.step(Action.MOVE_FORWARD)
    assert not f.collided and f.pose.x == pytest.approx(1.75)
    assert ctl.calls[-1] == {"action": "MoveAhead", "moveMagnitude": 0.25}


def test_rotation_and_heading_conventions(scene):
    scene.load("FloorPlan1")
    scene.reset(0)
    yaw0 = scene.pose.yaw
    f = scene.step(Action.ROTATE_LEFT)  # Unity's RotateLeft decreases rotation.y: semx yaw grows
    assert (f.pose.yaw - yaw0) % (2 * math.pi) == pytest.approx(math.radians(30))
    assert semx_yaw(0.0) == pytest.approx(math.pi / 2) and semx_yaw(90.0) == pytest.approx(0.0)
    assert unity_rotation(semx_yaw(123.0)) == pytest.approx(123.0)
    with pytest.raises(Exception, match="QUERY"):
        scene.step(Action.QUERY)


def test_top_down_from_reachable_positions(scene):
    scene.load("FloorPlan1")
    scene.reset(0)
    td = scene.top_down()
    assert td.reachable.sum() == 63 and td.cell_size == 0.25
    assert {label for _, label, _, _ in td.objects} == {"Mug", "Fridge"}
    r, c = td.cell_of(1.0, 1.0)
    assert td.reachable[r, c]


def test_missing_ai2thor_is_a_clear_error():
    pytest.importorskip("pydantic")
    try:
        import ai2thor  # noqa: F401
        pytest.skip("ai2thor is installed")
    except ImportError:
        pass
    s = Ai2ThorScene(Ai2ThorScene.Params(), PluginContext())
    with pytest.raises(Exception, match="pip install 'semx-ai2thor\\[ai2thor\\]'"):
        s.load("FloorPlan1")
