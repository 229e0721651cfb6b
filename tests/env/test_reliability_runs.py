"""What the env does with bad observations: NaN or infinite depth and empty segmentation repaired
and counted, an unusable frame refused naming the scene plugin, a start pose without free floor."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from semx.errors import PluginError, SemxError
from semx.spec import spec_from_mapping

from tests.helpers.runs import cli_train, meta, records, spec_dict

torch.set_num_threads(1)



# -- 6. bad observations -------------------------------------------------------------------


def _faulty_frames(monkeypatch, every=3):
    """Every ``every``-th frame of test-boxes: NaN, +inf and -inf depth pixels, and no segmentation."""
    from semx.scenes.world import BulletWorld

    real = BulletWorld.frame
    state = {"n": 0}

    def frame(self, *a, **k):
        f = real(self, *a, **k)
        state["n"] += 1
        if state["n"] % every:
            return f
        depth = f.depth.copy()
        depth[0, :3] = np.nan
        depth[1, :2] = np.inf
        depth[2, :1] = -np.inf
        return dataclasses.replace(f, depth=depth, seg=np.zeros((0, 0), dtype=np.int32))

    monkeypatch.setattr(BulletWorld, "frame", frame)
    return state


def test_nan_and_inf_depth_and_an_empty_segmentation_are_repaired_and_counted(tmp_path, monkeypatch):
    from semx.env import ExploreEnv

    state = _faulty_frames(monkeypatch)
    env = ExploreEnv(spec_from_mapping(spec_dict(layers=[{"name": "geometric", "params": {"mode": "world"}},
                                                          {"name": "objects"}],
                                                  weights={"geometric": 1.0, "objects": 1.0})))
    try:
        obs, info = env.reset(seed=0)
        seen = [info.get("repaired")]
        for _ in range(20):
            obs, reward, *_, info = env.step(np.array([0, 1, 0, 0], dtype=np.float32))
            assert np.isfinite(obs).all() and (0 <= obs).all() and (obs <= 1).all() and np.isfinite(reward)
            seen.append(info.get("repaired"))
        bad = [s for s in seen if s]
        assert len(bad) == state["n"] // 3 and all(s == {"depth_nonfinite_frames": 1, "depth_nonfinite_pixels": 6,
                                                        "seg_replaced": 1} for s in bad)
        assert env.repaired == {"depth_nonfinite_frames": len(bad), "depth_nonfinite_pixels": 6 * len(bad),
                                 "seg_replaced": len(bad)}
        assert np.isfinite(env.last_frame.depth).all()
    finally:
        env.close()


def test_repaired_observations_reach_metadata_and_a_warning(tmp_path, monkeypatch):
    _faulty_frames(monkeypatch, every=4)
    result, run = cli_train(tmp_path, spec_dict(layers=[{"name": "geometric"}], weights={"geometric": 1.0}))
    assert result.exit_code == 0, result.output
    obs = meta(run)["observations"]
    assert obs["depth_nonfinite_frames"] > 0 and obs["depth_nonfinite_pixels"] == 6 * obs["depth_nonfinite_frames"]
    assert obs["seg_replaced"] == obs["depth_nonfinite_frames"]
    assert f"{obs['depth_nonfinite_frames']} depth frames with NaN or infinite values" in result.stderr
    scalars = [r for r in records(run) if r["type"] == "scalars"]
    assert scalars[-1]["obs/depth_nonfinite_frames"] == obs["depth_nonfinite_frames"]


def test_an_unusable_frame_is_refused_naming_the_scene_plugin(monkeypatch):
    from semx.env import ExploreEnv
    from semx.scenes.world import BulletWorld

    real = BulletWorld.frame
    monkeypatch.setattr(BulletWorld, "frame", lambda self, *a, **k: dataclasses.replace(
        real(self, *a, **k), depth=np.zeros((0,), dtype=np.float32)))
    env = ExploreEnv(spec_from_mapping(spec_dict(layers=[], weights={})))
    try:
        with pytest.raises(PluginError, match=r"scene plugin semx 0.1.0 \[semx.scenes\] test-boxes = "
                                              r"semx.scenes.testboxes:TestBoxesScene returned an unusable frame "
                                              r"from reset\(\): depth of shape \(0,\)"):
            env.reset(seed=0)
    finally:
        env.close()


def test_a_start_pose_without_free_floor_is_searched_then_refused():
    from semx.protocols import CameraIntrinsics, PluginContext
    from semx.scenes.testboxes import TestBoxesParams, TestBoxesScene

    scene = TestBoxesScene(TestBoxesParams(renderer="tiny"),
                           PluginContext(seed=0, camera=CameraIntrinsics(width=32, height=24, fov_deg=90.0, height_m=1.5)))
    try:
        scene.load("boxes-01")
        free = scene._boxes
        rng = np.random.default_rng(0)
        # random draws that all land on an obstacle: the systematic search finds a free centre
        import semx.scenes.base as base

        real_blocked = base.blocked
        calls = {"n": 0}

        def blocked(boxes, x, y, r):
            calls["n"] += 1
            return True if calls["n"] <= 200 else real_blocked(boxes, x, y, r)

        base.blocked = blocked
        try:
            pose = scene._sample_pose(rng)
        finally:
            base.blocked = real_blocked
        assert not real_blocked(free, pose.x, pose.y, scene.radius) and scene.start_pose_fallbacks == 1
        # nowhere free: a clear error, never a start inside an obstacle
        scene._boxes = np.array([[-100.0, -100.0, 100.0, 100.0]])
        with pytest.raises(SemxError, match="scene 'boxes-01' has no free floor for the agent's start"):
            scene._sample_pose(rng)
    finally:
        scene.close()
