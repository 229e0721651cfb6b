"""What a run does when its parts misbehave: a VLM that always fails or raises, a reward layer
that raises, layer metrics, bad observations, a NaN loss, a disk that refuses writes."""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from typer.testing import CliRunner

from semx.training import checkpoints as ckpt
from semx.cli import app
from semx.errors import PluginError, SemxError
from semx.training.callbacks import run_callbacks
from semx.training.run_folder import RunFolder
from semx.spec import spec_from_mapping
from semx.training.trainer import Trainer

sys.path.insert(0, str(Path(__file__).parent))
from _chat_server import ChatServer  # noqa: E402

torch.set_num_threads(1)

KEY_ENV = "SEMX_RELIABILITY_KEY"


def spec_dict(steps=80, layers=None, weights=None, vlm=None, **train):
    data = {
        "seed": 3,
        "scene": {"plugin": "test-boxes", "scenes": "train", "params": {"renderer": "tiny"}},
        "env": {"width": 64, "height": 48, "state_size": 16, "max_steps": 20},
        "reward": {"layers": layers if layers is not None else [{"name": "semantic"}]},
        "agent": {"actor_hidden": [16], "critic_hidden": [16], "batch_size": 8, "learning_starts": 100_000,
                  "buffer_size": 500, "torch_threads": 1},
        "curriculum": [{"name": "p", "weights": weights if weights is not None else {"semantic": 1.0},
                        "steps": steps}],
        "train": {"checkpoint_every": 40, "keep_checkpoints": 3, "log_every": 20, "tensorboard": False, **train},
    }
    if vlm is not None:
        data["vlm"] = vlm
    return data


def cli_train(tmp_path, data, name="r"):
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    result = CliRunner().invoke(app, ["train", str(path), "--name", name, "--output-dir", str(tmp_path / "out"),
                                      "--quiet"])
    return result, tmp_path / "out" / name


def records(run):
    return [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]


def meta(run):
    return json.loads((run / "metadata.json").read_text())


# -- 2. a VLM whose every query fails ---------------------------------------------------------


@pytest.mark.parametrize("failure", ["http_401", "connection"])
def test_a_run_whose_every_vlm_query_fails_warns_and_records_it(tmp_path, monkeypatch, failure):
    monkeypatch.setenv(KEY_ENV, "sk-reliability-0123456789")
    with ChatServer([{"status": 401, "json": {"error": {"message": "bad key"}}}]) as srv:
        url = srv.base_url
        if failure == "http_401":
            vlm = {"plugin": "openai", "params": {"base_url": url, "api_key_env": KEY_ENV, "max_retries": 0}}
            result, run = cli_train(tmp_path, spec_dict(vlm=vlm))
    if failure == "connection":  # the port is closed now
        vlm = {"plugin": "openai", "params": {"base_url": url, "api_key_env": KEY_ENV, "max_retries": 0,
                                              "timeout_s": 2.0}}
        result, run = cli_train(tmp_path, spec_dict(vlm=vlm))
    assert result.exit_code == 3, result.output  # degraded: above vlm.max_failure_share (tests/test_run_status.py)
    warnings = [line for line in result.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 2, result.stderr  # once when the rate is high, once at the end
    assert f"10 of the first 10 VLM queries failed ({failure} 10)" in warnings[0]
    m = meta(run)
    n = m["vlm_failures"]["queries"]
    print(f"{failure}: {n} of {n} queries failed, warned at 10 and at the end")
    assert n >= 10 and m["vlm_failures"]["failed"] == n and m["vlm_failures"]["by_error"] == {failure: n}
    assert f"{n} of {n} VLM queries of this run failed ({failure} {n})" in warnings[1]
    assert m["status"] == "degraded" and m["vlm_stats"]["failures"] == n
    scalars = [r for r in records(run) if r["type"] == "scalars"]
    assert scalars[-1]["vlm/results_failed"] == n and scalars[-1][f"vlm/results_failed_{failure}"] == n
    episodes = [r for r in records(run) if r["type"] == "episode"]
    assert sum(e["vlm_failures"] for e in episodes) == sum(e["vlm_queries"] for e in episodes) > 0


def test_a_vlm_backend_that_always_raises_is_recorded_and_warned(tmp_path, monkeypatch):
    from semx.vlm.scene_oracle import SceneOracleBackend

    def broken(self, request):
        raise RuntimeError("backend bug")

    monkeypatch.setattr(SceneOracleBackend, "query", broken)
    result, run = cli_train(tmp_path, spec_dict())
    assert result.exit_code == 3, result.output  # degraded: every query failed
    m = meta(run)
    n = m["vlm_failures"]["queries"]
    assert n > 0 and m["vlm_internal_errors"] == n and m["vlm_failures"]["by_error"] == {"internal": n}
    assert f"{n} of them raised inside the backend (vlm_internal_errors)" in result.stderr
    scalars = [r for r in records(run) if r["type"] == "scalars"]
    assert scalars[-1]["vlm/internal_errors"] == n


def test_a_healthy_vlm_gives_no_warning(tmp_path):
    result, run = cli_train(tmp_path, spec_dict())
    assert result.exit_code == 0 and "warning" not in result.stderr, result.stderr
    m = meta(run)
    assert m["vlm_failures"]["queries"] > 0 and m["vlm_failures"]["failed"] == 0 and m["vlm_internal_errors"] == 0


# -- 3. a reward layer that raises ------------------------------------------------------------


@pytest.mark.parametrize("bad", ["raises", "nan"])
def test_a_reward_layer_that_fails_in_score_is_one_line_naming_the_plugin(tmp_path, monkeypatch, bad):
    from semx.protocols import LayerOutput
    from semx.rewards.semantic import SemanticLayer

    calls = {"n": 0}
    real = SemanticLayer.score

    def score(self, step):
        calls["n"] += 1
        if calls["n"] == 30:
            if bad == "raises":
                raise ZeroDivisionError("division by zero")
            return LayerOutput(float("nan"))
        return real(self, step)

    monkeypatch.setattr(SemanticLayer, "score", score)
    result, run = cli_train(tmp_path, spec_dict())
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    origin = "semx 0.1.0 [semx.reward_layers] semantic = semx.rewards.semantic:SemanticLayer"
    expected = ("raised in score(): ZeroDivisionError: division by zero" if bad == "raises"
                else "returned a reward term of nan from score()")
    assert lines[0] == f"reward layer 'semantic' (plugin {origin}) {expected}"
    assert meta(run)["status"] == "failed" and meta(run)["error"] == "PluginError"


# -- 4. layer metrics reach metrics.jsonl and TensorBoard ----------------------------------


def test_layer_metrics_reach_metrics_jsonl_and_tensorboard(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    data = spec_dict(steps=60, layers=[{"name": "geometric", "params": {"detector": "fast"}}, {"name": "semantic"}],
                     weights={"geometric": 1.0, "semantic": 1.0}, tensorboard=True)
    result, run = cli_train(tmp_path, data)
    assert result.exit_code == 0, result.output
    episodes = [r for r in records(run) if r["type"] == "episode"]
    assert len(episodes) == 3
    for ep in episodes:
        layers = ep["layers"]
        # per-step metrics summed over the episode; the mean is over the steps that reported them
        assert layers["semantic/query"]["sum"] == ep["vlm_queries"]
        assert layers["semantic/query"]["mean"] == pytest.approx(ep["vlm_queries"] / ep["length"])
        assert layers["geometric/new"]["sum"] >= 0 and "geometric/keypoints" in layers
        if ep["vlm_queries"]:
            assert "semantic/score" in layers and -1.0 <= layers["semantic/score"]["mean"] <= 1.0
    acc = EventAccumulator(str(run / "tb"))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert {"layers/semantic/query/sum", "layers/semantic/query/mean", "layers/geometric/new/sum"} <= tags
    values = [e.value for e in acc.Scalars("layers/semantic/query/sum")]
    assert values == pytest.approx([ep["layers"]["semantic/query"]["sum"] for ep in episodes])


# -- 6. bad observations and a NaN loss -------------------------------------------------------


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
        seen = [info.get("sanitised")]
        for _ in range(20):
            obs, reward, *_, info = env.step(np.array([0, 1, 0, 0], dtype=np.float32))
            assert np.isfinite(obs).all() and (0 <= obs).all() and (obs <= 1).all() and np.isfinite(reward)
            seen.append(info.get("sanitised"))
        bad = [s for s in seen if s]
        assert len(bad) == state["n"] // 3 and all(s == {"depth_nonfinite_frames": 1, "depth_nonfinite_pixels": 6,
                                                        "seg_replaced": 1} for s in bad)
        assert env.sanitised == {"depth_nonfinite_frames": len(bad), "depth_nonfinite_pixels": 6 * len(bad),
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


def _nan_after(monkeypatch, updates: int):
    """Batches turn NaN (rewards) from the ``updates``-th sample on."""
    from semx.agent.buffer import ReplayBuffer

    real = ReplayBuffer.sample
    state = {"n": 0}

    def sample(self, *a, **k):
        batch = real(self, *a, **k)
        state["n"] += 1
        if state["n"] >= updates:
            batch = dataclasses.replace(batch, rewards=batch.rewards * float("nan"))
        return batch

    monkeypatch.setattr(ReplayBuffer, "sample", sample)


def test_a_nan_loss_stops_the_run_with_a_checkpoint_of_the_last_good_state(tmp_path, monkeypatch):
    data = spec_dict(steps=100, layers=[{"name": "geometric"}], weights={"geometric": 1.0})
    data["agent"]["learning_starts"] = 20
    spec = spec_from_mapping(data)
    run = RunFolder.create(spec, "nan", tmp_path)
    trainer = Trainer(spec)
    trainer.callbacks = run_callbacks(run, spec)
    snapshots = {}

    from semx.training.events import Callback

    class Keep(Callback):  # the networks after each step (the last good ones before the NaN)
        def on_step(self, t, event):
            snapshots["actor"] = {k: v.clone() for k, v in t.agent.actor.state_dict().items()}
            snapshots["step"] = event.global_step
            return True

    trainer.callbacks.append(Keep())
    _nan_after(monkeypatch, 15)  # updates run from step 20 on: the 15th after step 34
    try:
        result = trainer.run()
    finally:
        trainer.close()
    assert result.interrupted and not result.completed and result.global_step == 34
    assert result.error == "the critic loss is nan (or its gradient is not finite) at step 34"
    data, path = ckpt.load_latest(run.checkpoints)
    assert path.name == "step-000000034.pt" and data["counters"]["global_step"] == 34
    for key, value in data["agent"]["actor"].items():
        assert torch.isfinite(value).all() and torch.equal(value, snapshots["actor"][key]), key
    for net in ("critic", "actor_target", "critic_target"):
        assert all(torch.isfinite(v).all() for v in data["agent"][net].values())
    assert snapshots["step"] == 33 and data["agent"]["updates"] == 14


def test_a_nan_loss_is_a_failed_run_with_one_error_line(tmp_path, monkeypatch):
    data = spec_dict(steps=100, layers=[{"name": "geometric"}], weights={"geometric": 1.0})
    data["agent"]["learning_starts"] = 20
    _nan_after(monkeypatch, 5)
    result, run = cli_train(tmp_path, data)
    assert result.exit_code == 1, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        "error: training stopped at step 24: the critic loss is nan (or its gradient is not finite); "
        "checkpoint step-000000024.pt holds the last good state"), result.stderr
    m = meta(run)
    assert m["status"] == "failed" and m["error"] == "NonFiniteLoss" and m["global_step"] == 24


# -- 7. disk problems (simulated in-process; the real tmpfs is in test_reliability_disk.py) ----


def test_a_full_disk_at_a_checkpoint_is_one_clear_line_and_keeps_the_earlier_ones(tmp_path, monkeypatch):
    import semx.training.checkpoints as checkpoint_module

    real = checkpoint_module.torch.save

    def save(payload, fh, *a, **k):
        if "step-000000080" in str(getattr(fh, "name", "")):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(payload, fh, *a, **k)

    monkeypatch.setattr(checkpoint_module.torch, "save", save)
    result, run = cli_train(tmp_path, spec_dict(steps=200))
    assert result.exit_code == 1, result.output
    lines = result.stderr.strip().splitlines()
    assert lines == [f"{run / 'checkpoints'}: cannot write the step-80 checkpoint: the disk is full "
                     "(No space left on device); the last one kept is step-000000040.pt"], result.stderr
    assert [p.name for p in ckpt.step_checkpoints(run / "checkpoints")] == ["step-000000040.pt"]
    assert not list((run / "checkpoints").glob(".*"))
    ckpt.load(run / "checkpoints" / "step-000000040.pt")
    m = meta(run)
    assert m["status"] == "failed" and m["error"] == "DiskError" and m["global_step"] == 80

    monkeypatch.setattr(checkpoint_module.torch, "save", real)
    done = CliRunner().invoke(app, ["train", "--resume", str(run), "--quiet"])
    assert done.exit_code == 0, done.output
    assert ckpt.load_latest(run / "checkpoints")[0]["counters"]["global_step"] == 200


def test_a_read_only_or_full_output_folder_is_refused_before_training(tmp_path, monkeypatch):
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, *a, **k: False if mode & os.W_OK else real_access(p, mode))
    result, run = cli_train(tmp_path, spec_dict())
    assert result.exit_code == 2 and "cannot write the run folder: no write permission" in result.stderr, result.output
    assert not (tmp_path / "out").exists()
    monkeypatch.setattr(os, "access", real_access)

    class Full:
        f_flag, f_bavail, f_frsize = 0, 10, 4096

    monkeypatch.setattr(os, "statvfs", lambda p: Full())
    result, run = cli_train(tmp_path, spec_dict())
    assert result.exit_code == 2, result.output
    assert "only 0.0 MB free on" in result.stderr and "this run's last checkpoint needs about" in result.stderr
    assert not (tmp_path / "out").exists()
