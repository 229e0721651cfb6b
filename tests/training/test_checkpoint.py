"""Checkpoints and resume: atomic files, fallback, shape checks, SIGKILL and SIGTERM mid-phase."""

import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
import torch
import yaml

from semx.training import checkpoints as ckpt
from semx.errors import CheckpointError
from semx.training.callbacks import run_callbacks
from semx.training.run_folder import RunFolder
from semx.training.state import prepare_resume
from semx.spec import spec_from_mapping
from semx.training.trainer import Trainer

from tests.helpers.chat_server import ChatServer
from tests.helpers.trainer import run_trainer
from tests.helpers.specs import boxes_scene, tiny_env

torch.set_num_threads(1)

SPEC = {
    "seed": 11,
    "scene": boxes_scene(scenes=None, renderer=None),
    "env": tiny_env(max_steps=30),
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
    trainer, result = run_trainer(spec)
    assert (result.global_step, trainer.phase_index, len(trainer.buffer)) == (600, 3, 600)
    # what the resumed run wrote depends on the resume being right, not only on the step budget:
    # the transitions saved before the kill are kept as they were (their raw terms, actions,
    # collision flags), the phase-2 end checkpoint has phase 2's counters
    k = c["global_step"]
    for field in ("obs", "terms", "actions", "collided"):
        assert torch.equal(torch.as_tensor(final["buffer"][field][:k]), torch.as_tensor(data["buffer"][field][:k])), field
    assert len(final["buffer"]["terms"]) == 600
    p2 = ckpt.load(run / "checkpoints" / "phase-2.pt")["counters"]
    assert (p2["phase_index"], p2["phase_step"], p2["global_step"]) == (2, 0, 400)
    assert p2["episodes"] > c["episodes"]
    # metrics.jsonl: every log interval exactly once across the kill, no episode logged twice,
    # and missing only episodes that were cut (two phase changes, the end, the resume)
    records = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in records if r["type"] == "scalars"] == list(range(50, 601, 50))
    assert [(r["type"], r["phase"]) for r in records if r["type"].startswith("phase_")] == [
        ("phase_start", 0), ("phase_end", 0), ("phase_start", 1), ("phase_resume", 1), ("phase_end", 1),
        ("phase_start", 2), ("phase_end", 2)]
    episodes = [r["episode"] for r in records if r["type"] == "episode"]
    assert episodes == sorted(set(episodes))
    assert episodes[-1] < fc["episodes"] and len(set(range(fc["episodes"])) - set(episodes)) <= 4
    steps = [r["step"] for r in records]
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

    latest = ckpt.step_checkpoints(run / "checkpoints")[-1]
    latest.write_bytes(latest.read_bytes()[:1000])  # torn: the resume falls back to step 200
    done = subprocess.run([*SEMX, "train", "--resume", str(run), "--quiet"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    warnings_ = [line for line in done.stderr.splitlines() if "warning" in line.lower()]
    assert len(warnings_) == 1 and warnings_[0].startswith(f"warning: {latest}: unreadable checkpoint")
    assert "Warning:" not in done.stderr and "warnings.warn" not in done.stderr
    assert "phase 2, step 0 of the phase, 200 in all" in done.stderr
    # the rate is this session's 400 steps over this session's time, the total said apart
    assert "trained 400 steps in " in done.stdout and ", 600 in all," in done.stdout


import json  # noqa: E402


def test_atomic_write_rotation_fallback_and_shape_check(tmp_path):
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
    skipped = []
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the fallback reports through `skipped`, never a warning
        data, path = ckpt.load_latest(run.checkpoints, skipped)
    assert path == steps[0] and data["counters"]["global_step"] == 80
    assert [p for p, _ in skipped] == [steps[-1]] and "unreadable checkpoint" in skipped[0][1]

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


def test_saved_spec_loads_back_as_exactly_the_resolved_spec(tmp_path):
    # names that merely contain a secret word are ordinary settings and must all be kept
    spec = spec_from_mapping({**SPEC, "vlm": {"plugin": "openai", "params": {
        "api_key_env": "MY_KEY", "model": "gpt-4o", "max_tokens": 77, "price_input_per_mtok": 1.5}},
        "detector": {"plugin": "oracle-seg", "params": {"tokenizer": "x", "secret_sauce_level": 3}}})
    run = RunFolder.create(spec, "s", tmp_path)
    loaded = run.load_spec()
    assert loaded == spec and loaded.spec_hash() == spec.spec_hash()
    assert loaded.vlm.params["max_tokens"] == 77 and loaded.detector.params["tokenizer"] == "x"


@pytest.mark.parametrize("key", ["api_key", "token", "Password", "access_token", "bearer", "secret"])
def test_a_secret_valued_param_is_refused_with_one_line(tmp_path, key):
    spec_path = write_spec(tmp_path)
    bad = subprocess.run([*SEMX, "train", str(spec_path), "--set", "vlm.plugin=openai",
                          "--set", f"vlm.params.{key}=sk-not-a-real-key-123", "--output-dir", "out"],
                         cwd=tmp_path, capture_output=True, text=True)
    assert bad.returncode == 2, bad.stderr
    lines = bad.stderr.strip().splitlines()
    assert len(lines) == 1 and f"vlm.params.{key}:" in lines[0] and f"`{key}_env`" in lines[0], bad.stderr
    assert "sk-not-a-real-key-123" not in bad.stderr and not (tmp_path / "out").exists()


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_cuda_device_without_cuda_is_one_line_exit_2(tmp_path):
    spec_path = write_spec(tmp_path)
    bad = subprocess.run([*SEMX, "train", str(spec_path), "--set", "agent.device=cuda", "--output-dir", "out",
                          "--name", "gpu"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2, bad.stderr
    lines = bad.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("agent.device: 'cuda' is not available here"), bad.stderr
    assert not (tmp_path / "out").exists()
    from semx.agent.ddpg import resolve_device

    assert resolve_device("auto") == "cpu"


def test_a_run_that_dies_is_marked_failed(tmp_path):
    spec_path = write_spec(tmp_path)
    proc = semx_train(str(spec_path), "--name", "dies", "--output-dir", "out", cwd=tmp_path)
    run = tmp_path / "out" / "dies"
    wait_for_step(run / "checkpoints", 50, proc)
    # the checkpoint folder turns into a file: the next checkpoint write fails unexpectedly
    (run / "checkpoints").rename(run / "checkpoints.moved")
    (run / "checkpoints").write_text("not a folder")
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 1, err
    assert "Traceback" not in err and err.startswith("error: ")
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["status"] == "failed" and meta["error"] == err.split(":")[1].strip()
    assert 50 <= meta["global_step"] < 600


KEY = "sk-run-SECRET-0a1b2c3d4e5f6789"
KEY_ENV = "SEMX_RUN_TEST_KEY"


def test_openai_run_keeps_its_budget_across_a_resume_and_writes_no_key(tmp_path):
    budget = 3
    spec = {**SPEC,
            "reward": {"layers": [{"name": "semantic", "params": {"consecutive_penalty": 0.0}}]},
            "vlm": {"plugin": "openai", "cache": {"mode": "record"}, "params": {
                "api_key_env": KEY_ENV, "timeout_s": 5.0, "max_retries": 0, "max_queries": budget}},
            # random actions all along: a query about every 4th step, in both sessions
            "agent": {**SPEC["agent"], "learning_starts": 10_000},
            "curriculum": [{"name": "semantic", "weights": {"semantic": 1.0}, "steps": 400}]}
    spec_path = tmp_path / "vlm.yaml"
    spec_path.write_text(yaml.safe_dump(spec))
    env = {**os.environ, KEY_ENV: KEY}
    run = tmp_path / "out" / "vlm"
    with ChatServer([{"content": '{"score": 0.6, "reason": "open"}'}]) as srv:
        spec["vlm"]["params"]["base_url"] = srv.base_url
        spec_path.write_text(yaml.safe_dump(spec))
        proc = subprocess.Popen([*SEMX, "train", str(spec_path), "--name", "vlm", "--output-dir", "out", "--quiet"],
                                cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        deadline = time.monotonic() + 120
        while srv.count < budget:
            assert time.monotonic() < deadline and proc.poll() is None, proc.communicate()
            time.sleep(0.01)
        proc.send_signal(signal.SIGTERM)
        out1, err1 = proc.communicate(timeout=60)
        assert proc.returncode == 143, err1
        assert srv.count == budget and srv.requests[0]["headers"]["authorization"] == f"Bearer {KEY}"
        saved, _ = ckpt.load_latest(run / "checkpoints")
        assert saved["vlm"]["inner"]["counters"]["live_queries"] == budget

        done = subprocess.run([*SEMX, "train", "--resume", str(run), "--quiet"], cwd=tmp_path,
                              capture_output=True, text=True, timeout=300, env=env)
        assert done.returncode == 0, done.stderr
        assert srv.count == budget  # the resumed run knew its budget was spent: nothing more was sent

    meta = json.loads((run / "metadata.json").read_text())
    stats = meta["vlm_stats"]
    assert stats["live/live_queries"] == budget and stats["live/failures_budget"] > 0
    assert stats["live/cost_usd"] > 0 and stats["queries"] == stats["hits"] + stats["misses"]
    scalars = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    scalars = [r for r in scalars if r["type"] == "scalars"]
    assert scalars and all("vlm/live/cost_usd" in r and "vlm/hits" in r for r in scalars)
    assert scalars[-1]["vlm/live/live_queries"] == budget

    # the key went to the server only: no file of the run, nor its output, holds it
    files = [f for f in run.rglob("*") if f.is_file()]
    kinds = {f.suffix for f in files} | {f.name for f in files}
    assert {"spec.yaml", "metadata.json", "metrics.jsonl", "vlm_cache.sqlite", ".pt"} <= kinds
    assert any(f.name.startswith("events.out.tfevents") for f in files)
    for f in files:
        assert KEY.encode() not in f.read_bytes(), f
    for text in (out1, err1, done.stdout, done.stderr):
        assert KEY not in text
