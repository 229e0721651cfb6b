"""The scene-oracle proxy: privileged, deterministic, per-episode memory, scores in [-1, 1]."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.helpers.pb_scene import PbScene

from semx.protocols import CameraIntrinsics, PluginContext, Pose, VlmRequest
from semx.registry import Registry, protocol_problems
from semx.vlm.prompt import DEFAULT_PROMPT
from semx.vlm.scene_oracle import SceneOracleBackend

CAM = CameraIntrinsics(160, 120, 60.0, height_m=1.0)


@pytest.fixture(scope="module")
def room():
    s = PbScene()
    s.add_box("", (0.6, 0.0, 1.0), (0.05, 2.0, 1.0), (0.7, 0.7, 0.7, 1.0))  # a wall 0.55 m ahead (+x)
    s.add_box("chair", (-3.0, 0.5, 0.4), (0.3, 0.3, 0.4), (0.2, 0.6, 0.2, 1.0))  # behind, far side
    s.add_box("table", (-4.0, -0.6, 0.4), (0.4, 0.4, 0.4), (0.6, 0.3, 0.1, 1.0))
    yield s
    s.close()


def ask(oracle, frame):
    return oracle.query(VlmRequest(image=frame.rgb, prompt=DEFAULT_PROMPT, frame=frame))


def test_open_view_with_new_objects_beats_a_wall(room):
    oracle = SceneOracleBackend(SceneOracleBackend.Params(), PluginContext())
    wall = ask(oracle, room.render(Pose(0, 0, 0), CAM))
    oracle.reset(0)
    open_ = ask(oracle, room.render(Pose(0, 0, math.pi), CAM))
    assert wall.ok and open_.ok
    assert -1.0 <= wall.score < 0.0 < open_.score <= 1.0
    assert "chair" in open_.reason and "table" in open_.reason


UNCALIBRATED = dict(raw_low=0.0, center=0.5, raw_high=1.0)  # SC = 2·raw − 1


def test_memory_lowers_a_repeated_view_and_reset_clears_it(room):
    oracle = SceneOracleBackend(SceneOracleBackend.Params(**UNCALIBRATED, unexplored_cells_cap=1), PluginContext())
    frame = room.render(Pose(0, 0, math.pi), CAM)
    first, second = ask(oracle, frame).score, ask(oracle, frame).score
    assert second < first  # no new classes, nothing unexplored
    # the hand-computed parts: s_new = 1 then 0, s_unexplored = 1 then 0, s_open the same
    assert first - second == pytest.approx(2 * (0.4 + 0.3) / 1.0)
    oracle.reset(0)
    assert ask(oracle, frame).score == first
    other = SceneOracleBackend(SceneOracleBackend.Params(**UNCALIBRATED, unexplored_cells_cap=1), PluginContext(seed=99))
    assert ask(other, frame).score == first  # deterministic, seed-free


def test_weights_shape_the_score(room):
    frame = room.render(Pose(0, 0, 0), CAM)  # a wall: no objects, nothing open
    only_new = SceneOracleBackend(SceneOracleBackend.Params(w_new=1, w_open=0, w_unexplored=0), PluginContext())
    assert ask(only_new, frame).score == -1.0
    with pytest.raises(ValueError, match="positive"):
        SceneOracleBackend.Params(w_new=0, w_open=0, w_unexplored=0)


def test_without_frame_is_a_counted_failure():
    oracle = SceneOracleBackend(SceneOracleBackend.Params(), PluginContext())
    r = oracle.query(VlmRequest(image=np.zeros((4, 4, 3), np.uint8), prompt="p"))
    assert not r.ok and r.error == "no_frame" and oracle.stats()["failures"] == 1


def test_registry_and_protocol():
    b = Registry().create("vlm_backend", "scene-oracle", {"open_depth_m": 2.0})
    assert protocol_problems("vlm_backend", b) == []
    assert b.backend_name == "scene-oracle"
