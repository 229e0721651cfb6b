"""Checkpoints and resume: atomic files, fallback, shape checks, SIGKILL and SIGTERM mid-phase."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml

from semx import checkpoint as ckpt
from semx.errors import CheckpointError
from semx.runs import RunFolder, prepare_resume, run_callbacks
from semx.spec import spec_from_mapping
from semx.train import Trainer

torch.set_num_threads(1)

SPEC = {
    "seed": 11,
    "scene": {"plugin": "test-boxes"},
    "env": {"width": 64, "height": 48, "state_size": 16, "max_steps": 30},
    "agent": {"actor_hidden": [16], "critic_hidden": [16], "batch_size": 16, "learning_starts": 30,
              "buffer_size": 2000, "torch_threads": 1},
    "curriculum": [
        {"name": "geometric", "weights": {"geometric": 1.0}, "steps": 200},
        {"name": "object-aware", "weights": {"geometric": 0.25, "objects": 0.75}, "steps": 200},
        {"name": "semantic", "weights": {"geometric": 0.25, "objects": 0.75, "semantic": 2.0}, "steps": 200},
    ],
    "train": {"checkpoint_every": 50, "keep_checkpoints": 2, "log_every": 50},
}
SEMX = [sys.executable, "-m", "semx"]


def write_spec(tmp_path, **train):
    data = {**SPEC, "train": {**SPEC["train"], **train}}
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def semx_train(*args, cwd):
    return subprocess.Popen([*SEMX, "train", *args, "--quiet"], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def wait_for_step(folder: Path, at_least: int, proc, timeout=120.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        steps = [int(p.stem.split("-")[1]) for p in ckpt.step_checkpoints(folder)]
        if steps and max(steps) >= at_least:
            return max(steps)
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError("no checkpoint appeared in time")


def test_sigkill_mid_phase_then_resume_matches_an_uninterrupted_run(tmp_path):
    spec_path = write_spec(tmp_path)
    proc = semx_train(str(spec_path), "--name", "killed", "--output-dir", "out", cwd=tmp_path)
    run = tmp_path / "out" / "killed"
    wait_for_step(run / "checkpoints", 250, proc)  # inside phase 2
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    data, path = ckpt.load_latest(run / "checkpoints")
    c = data["counters"]
    assert c["phase_index"] == 1 and 0 < c["phase_step"] < 200
    assert c["global_step"] == 200 + c["phase_step"]
    assert data["buffer"]["size"] == c["global_step"]
    assert (run / "checkpoints" / "phase-1.pt").is_file() and not (run / "checkpoints" / "phase-2.pt").exists()

    done = subprocess.run([*SEMX, "train", "--resume", str(run), "--quiet"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"phase 2, step {c['phase_step']} of the phase, {c['global_step']} in all" in done.stderr
    assert f"semx eval {run} --scenes test" in done.stdout

    final, _ = ckpt.load_latest(run / "checkpoints")
    fc = final["counters"]
    assert (fc["phase_index"], fc["phase_step"], fc["global_step"]) == (3, 0, 600)
    assert final["buffer"]["size"] == 600
    assert sorted(ckpt.phase_checkpoints(run / "checkpoints")) == [1, 2, 3]

    # the uninterrupted run of the same spec ends on the same counters and buffer size
    spec = spec_from_mapping(yaml.safe_load(spec_path.read_text()))
    trainer = Trainer(spec)
    try:
        result = trainer.run()
    finally:
        trainer.close()
    assert (result.global_step, trainer.phase_index, len(trainer.buffer)) == (600, 3, 600)
    # the metrics log has no records from after the checkpoint that the kill lost
    import json

    steps = [json.loads(line)["step"] for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert steps == sorted(steps) and steps[-1] == 600


def test_sigterm_writes_a_checkpoint_then_exits(tmp_path):
    spec_path = write_spec(tmp_path, checkpoint_every=100000)
    proc = semx_train(str(spec_path), "--name", "term", "--output-dir", "out", cwd=tmp_path)
    run = tmp_path / "out" / "term"
    deadline = time.monotonic() + 120
    while not (run / "checkpoints" / "phase-1.pt").exists():  # phase 1 ends at step 200
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "semx train --resume" in out
    data, _ = ckpt.load_latest(run / "checkpoints")
    assert data["counters"]["global_step"] > 200
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["status"] == "interrupted" and meta["global_step"] == data["counters"]["global_step"]


import json  # noqa: E402


def test_atomic_write_rotation_fallback_and_shape_check(tmp_path, recwarn):
    spec = spec_from_mapping({**SPEC, "curriculum": [{"name": "p", "weights": {"geometric": 1.0}, "steps": 120}],
                              "train": {"checkpoint_every": 40, "keep_checkpoints": 2, "log_every": 40}})
    run = RunFolder.create(spec, "r", tmp_path)
    trainer = Trainer(spec)
    trainer.callbacks = run_callbacks(run, spec)
    try:
        trainer.run()
    finally:
        trainer.close()
    steps = ckpt.step_checkpoints(run.checkpoints)
    assert [p.name for p in steps] == ["step-000000080.pt", "step-000000120.pt"]
    assert not list(run.checkpoints.glob(".*tmp*"))
    data = torch.load(steps[-1], weights_only=True)  # only tensors and primitive containers
    assert data["header"]["obs_shape"] == [16] and data["header"]["action_shape"] == [4]

    steps[-1].write_bytes(steps[-1].read_bytes()[:1000])  # a torn latest checkpoint
    data, path = ckpt.load_latest(run.checkpoints)
    assert path == steps[0] and data["counters"]["global_step"] == 80
    assert any("falling back" in str(w.message) for w in recwarn)

    with pytest.raises(CheckpointError, match=r"observation shape \(16,\) does not fit the spec's \(8,\)"):
        ckpt.check_fits(data, (8,), (4,), source="x")
    other = spec.model_copy(update={"env": spec.env.model_copy(update={"state_size": 8})})
    t2 = Trainer(other)
    try:
        with pytest.raises(CheckpointError, match="does not fit"):
            prepare_resume(run, t2)
    finally:
        t2.close()
    with pytest.raises(CheckpointError, match="not a semx checkpoint|unreadable"):
        (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
        ckpt.load(tmp_path / "junk.pt")


def test_phase_checkpoint_loads_into_a_fresh_agent(tmp_path):
    spec = spec_from_mapping({**SPEC, "curriculum": [{"name": "p", "weights": {"geometric": 1.0}, "steps": 40}],
                              "train": {"tensorboard": False}})
    run = RunFolder.create(spec, "p", tmp_path)
    trainer = Trainer(spec)
    trainer.callbacks = run_callbacks(run, spec)
    try:
        trainer.run()
        data = ckpt.load(run.checkpoints / "phase-1.pt")
        assert data["phase"] == {"number": 1, "name": "p"} and "buffer" not in data
        fresh = Trainer(spec.model_copy(update={"seed": 99}))
        fresh.agent.load_state_dict(data["agent"])
        obs = torch.rand(16).numpy()
        assert (fresh.agent.act(obs) == trainer.agent.act(obs)).all()
        fresh.close()
    finally:
        trainer.close()


def test_invalid_input_exits_2_and_writes_no_run_folder(tmp_path):
    spec_path = write_spec(tmp_path)
    bad = subprocess.run([*SEMX, "train", str(spec_path), "--set", "agent.batch_size=0", "--output-dir", "out",
                          "--name", "bad"], cwd=tmp_path, capture_output=True, text=True)
    assert bad.returncode == 2 and "agent.batch_size" in bad.stderr and "Traceback" not in bad.stderr
    missing = subprocess.run([*SEMX, "train", "--resume", "nowhere"], cwd=tmp_path, capture_output=True, text=True)
    assert missing.returncode == 2 and "not a run folder" in missing.stderr
    assert not (tmp_path / "out").exists() and not (tmp_path / "runs").exists()


def test_run_folder_never_holds_an_api_key(tmp_path):
    spec = spec_from_mapping({**SPEC, "vlm": {"plugin": "openai", "params": {
        "api_key": "sk-not-a-real-key-123", "api_key_env": "MY_KEY", "model": "gpt-4o"}}})
    run = RunFolder.create(spec, "s", tmp_path)
    text = run.spec_path.read_text()
    assert "sk-not-a-real-key-123" not in text and "api_key:" not in text
    assert "api_key_env: MY_KEY" in text
