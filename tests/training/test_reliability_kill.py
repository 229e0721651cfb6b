"""Kill at any time, lose at most one checkpoint interval; a damaged checkpoint is refused whole.

``semx train`` runs in a subprocess through a small wrapper that writes checkpoints slowly (so a
kill can land inside a write) and records the step the run is at (so the test knows what a kill
cut). It is SIGKILLed at a mid-phase point, during a checkpoint write, or right after a phase
ended, then resumed; the last resume must end with the counters, buffer, phase checkpoints and
metric records of an uninterrupted run.
"""

from __future__ import annotations

import json
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml

from semx.training import checkpoints as ckpt
from semx.errors import CheckpointError
from semx.training.callbacks import run_callbacks
from semx.training.run_folder import RunFolder
from semx.spec import spec_from_mapping
from semx.training.trainer import Trainer
from tests.helpers.specs import boxes_scene, tiny_env

torch.set_num_threads(1)

PHASE_STEPS = 100
EVERY = 25
LOG_EVERY = 25

WRAPPER = r'''
import io, os, sys, time
import semx.training.checkpoints as c
import semx.training.trainer as t

real_save = c.torch.save
def slow_save(obj, fh, *a, **k):  # ten chunks, 20 ms apart: a kill can land inside a write
    buf = io.BytesIO()
    real_save(obj, buf, *a, **k)
    data = buf.getvalue()
    n = max(1, len(data) // 10)
    for i in range(0, len(data), n):
        fh.write(data[i:i + n]); fh.flush(); time.sleep(0.02)
c.torch.save = slow_save

fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT, 0o644)
real_step = t.Collector.step
def step(self, global_step, *a, **k):  # the step under way, for the test to read after a kill
    os.pwrite(fd, b"%12d" % (global_step + 1), 0)
    return real_step(self, global_step, *a, **k)
t.Collector.step = step

from semx.cli import app
sys.argv = ["semx", *sys.argv[2:]]
app()
'''


def spec_dict(phase_steps=PHASE_STEPS):
    return {
        "seed": 13,
        "scene": boxes_scene(),
        "env": tiny_env(),
        "agent": {"actor_hidden": [16], "critic_hidden": [16], "batch_size": 8, "learning_starts": 20,
                  "buffer_size": 4 * phase_steps, "torch_threads": 1},
        "curriculum": [
            {"name": "geometric", "weights": {"geometric": 1.0}, "steps": phase_steps},
            {"name": "object-aware", "weights": {"geometric": 0.25, "objects": 0.75}, "steps": phase_steps},
            {"name": "semantic", "weights": {"geometric": 0.25, "objects": 0.75, "semantic": 2.0},
             "steps": phase_steps},
        ],
        "train": {"checkpoint_every": EVERY, "keep_checkpoints": 2, "log_every": LOG_EVERY, "tensorboard": False},
    }


class Harness:
    def __init__(self, tmp_path: Path, phase_steps=PHASE_STEPS):
        self.tmp = tmp_path
        self.phase_steps = phase_steps
        self.wrapper = tmp_path / "wrapper.py"
        self.wrapper.write_text(WRAPPER)
        self.spec = tmp_path / "kill.yaml"
        self.spec.write_text(yaml.safe_dump(spec_dict(phase_steps)))
        self.stepfile = tmp_path / "step"
        self.run = tmp_path / "out" / "k"
        self.folder = self.run / "checkpoints"
        self.kills: list[tuple[str, int, int]] = []  # (kind, step under way, step resumed from)

    def start(self) -> subprocess.Popen:
        args = ["train", "--resume", str(self.run)] if (self.run / "spec.yaml").exists() else \
            ["train", str(self.spec), "--name", "k", "--output-dir", "out"]
        return subprocess.Popen([sys.executable, str(self.wrapper), str(self.stepfile), *args, "--quiet"],
                                cwd=self.tmp, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def step_now(self) -> int:
        try:
            return int(self.stepfile.read_text() or 0)
        except (OSError, ValueError):
            return 0

    def wait(self, proc, until, timeout=240.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if until():
                return True
            if proc.poll() is not None:
                return False
            time.sleep(0.003)
        raise AssertionError("the kill point never came")

    def kill(self, proc, kind: str, rng: random.Random) -> bool:
        """SIGKILL ``proc`` at a point of ``kind``; False when the run ended before it."""
        total = 3 * self.phase_steps
        start = self.step_now()
        if kind == "mid-phase":
            target = min(total - 5, start + rng.randint(EVERY, 3 * EVERY))
            ok = self.wait(proc, lambda: self.step_now() >= target)
        elif kind == "checkpoint-write":
            ok = self.wait(proc, lambda: any(p.name.startswith(".") and ".tmp-" in p.name
                                             for p in self.folder.glob(".*")) and self.step_now() > start)
        elif kind == "between-phases":
            done = set(ckpt.phase_checkpoints(self.folder))
            ok = self.wait(proc, lambda: set(ckpt.phase_checkpoints(self.folder)) - done)
        else:
            raise ValueError(kind)
        if not ok:
            return False
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        at = self.step_now()
        self.check_after_kill(kind, at)
        return True

    def check_after_kill(self, kind: str, at: int) -> None:
        # every file under a real name is a whole checkpoint; the newest is at most one interval back
        for path in [*ckpt.step_checkpoints(self.folder), *ckpt.phase_checkpoints(self.folder).values()]:
            ckpt.load(path)
        found = ckpt.load_latest(self.folder)
        resumed = 0 if found is None else found[0]["counters"]["global_step"]
        assert at - EVERY <= resumed <= at, (kind, at, resumed)
        self.kills.append((kind, at, resumed))

    def finish(self) -> subprocess.CompletedProcess:
        found = ckpt.load_latest(self.folder)
        done = subprocess.run([sys.executable, str(self.wrapper), str(self.stepfile), "train", "--resume",
                               str(self.run), "--quiet"], cwd=self.tmp, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
        if found is not None and found[0]["counters"]["phase_index"] < 3:
            c = found[0]["counters"]
            assert (f"phase {c['phase_index'] + 1}, step {c['phase_step']} of the phase, "
                    f"{c['global_step']} in all") in done.stderr
        return done

    def check_finished(self) -> None:
        total = 3 * self.phase_steps
        final, _ = ckpt.load_latest(self.folder)
        assert (final["counters"]["phase_index"], final["counters"]["phase_step"],
                final["counters"]["global_step"]) == (3, 0, total)
        assert final["buffer"]["size"] == total and len(final["buffer"]["terms"]) == total
        phases = ckpt.phase_checkpoints(self.folder)
        assert sorted(phases) == [1, 2, 3]
        for k, path in phases.items():
            c = ckpt.load(path)["counters"]
            assert (c["phase_index"], c["phase_step"], c["global_step"]) == (k, 0, k * self.phase_steps)
        assert not [p for p in self.folder.iterdir() if p.name.startswith(".")]  # no temp file left
        records = [json.loads(line) for line in (self.run / "metrics.jsonl").read_text().splitlines()]
        assert [r["step"] for r in records if r["type"] == "scalars"] == list(range(LOG_EVERY, total + 1, LOG_EVERY))
        starts = [r["phase"] for r in records if r["type"] == "phase_start"]
        ends = [r["phase"] for r in records if r["type"] == "phase_end"]
        assert starts == [0, 1, 2] and ends == [0, 1, 2]
        steps = [r["step"] for r in records]
        assert steps == sorted(steps) and steps[-1] == total
        episodes = [r["episode"] for r in records if r["type"] == "episode"]
        assert episodes == sorted(set(episodes))
        meta = json.loads((self.run / "metadata.json").read_text())
        assert meta["status"] == "completed" and meta["global_step"] == total


def test_sigkill_during_a_checkpoint_write_then_resume_finishes(tmp_path):
    """The fast variant: one kill inside a checkpoint write (the temp file is there), then resume."""
    h = Harness(tmp_path)
    proc = h.start()
    assert h.kill(proc, "checkpoint-write", random.Random(0))
    kind, at, resumed = h.kills[0]
    assert resumed < at  # the write that was cut did not count: the previous checkpoint is used
    print("kills (kind, step under way, step resumed from):", h.kills)
    h.finish()
    h.check_finished()


@pytest.mark.slow
def test_sigkill_at_random_points_then_resume_finishes(tmp_path):
    """The slow variant: eight kills at random points of each kind, one run resumed after each."""
    rng = random.Random(20261215)
    h = Harness(tmp_path, phase_steps=200)
    kinds = ["mid-phase", "checkpoint-write", "between-phases"]
    plan = [rng.choice(kinds) for _ in range(8)]
    for kind in plan:
        proc = h.start()
        if not h.kill(proc, kind, rng):
            proc.communicate()
            break
    assert {k for k, _, _ in h.kills} == set(kinds), h.kills
    h.finish()
    h.check_finished()
    print("kills:", h.kills)


# -- damaged checkpoints are refused whole ---------------------------------------------------


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("trained")
    data = spec_dict(phase_steps=30)
    spec = spec_from_mapping(data)
    run = RunFolder.create(spec, "t", tmp)
    trainer = Trainer(spec)
    trainer.callbacks = run_callbacks(run, spec)
    try:
        trainer.run()
    finally:
        trainer.close()
    return spec, run


def fresh_state(trainer):
    return {k: v.clone() for k, v in trainer.agent.actor.state_dict().items()}, \
        (trainer.phase_index, trainer.phase_step, trainer.global_step, len(trainer.buffer))


@pytest.mark.parametrize("cut", [0.0, 0.1, 0.5, 0.9, 0.999])
def test_a_truncated_checkpoint_is_refused(trained, tmp_path, cut):
    _, run = trained
    good = ckpt.step_checkpoints(run.checkpoints)[-1].read_bytes()
    path = tmp_path / "step-000000001.pt"
    path.write_bytes(good[: int(len(good) * cut)])
    with pytest.raises(CheckpointError, match="unreadable checkpoint|not a semx checkpoint"):
        ckpt.load(path)


def test_random_bytes_and_foreign_files_are_refused(tmp_path):
    rng = random.Random(1)
    (tmp_path / "random.pt").write_bytes(bytes(rng.getrandbits(8) for _ in range(4096)))
    torch.save({"weights": torch.zeros(3)}, tmp_path / "foreign.pt")
    torch.save([1, 2, 3], tmp_path / "list.pt")
    torch.save({"header": {"format": 99}}, tmp_path / "future.pt")
    for name, message in [("random.pt", "unreadable checkpoint"), ("foreign.pt", "not a semx checkpoint"),
                          ("list.pt", "not a semx checkpoint"), ("future.pt", "format 99")]:
        with pytest.raises(CheckpointError, match=message):
            ckpt.load(tmp_path / name)


def _tampered(data, how):
    import copy

    data = copy.deepcopy(data)
    if how == "actor weight shape":
        key = next(iter(data["agent"]["actor"]))
        data["agent"]["actor"][key] = torch.zeros(3, 3)
    elif how == "critic weight dtype":
        key = next(iter(data["agent"]["critic"]))
        data["agent"]["critic"][key] = data["agent"]["critic"][key].double()
    elif how == "extra layer":
        data["agent"]["actor"]["net.9.weight"] = torch.zeros(2, 2)
    elif how == "buffer obs width":
        data["buffer"]["obs"] = torch.zeros(len(data["buffer"]["obs"]), 7)
    elif how == "buffer too long":
        data["buffer"]["actions"] = torch.zeros(10_000, 4)
    elif how == "negative counter":
        data["counters"]["global_step"] = -5
    elif how == "optimiser state":
        data["agent"]["critic_opt"] = {"state": {}, "param_groups": "garbage"}
    elif how == "missing section":
        del data["learner"]
    return data


@pytest.mark.parametrize("how", ["actor weight shape", "critic weight dtype", "extra layer", "buffer obs width",
                                 "buffer too long", "negative counter", "optimiser state", "missing section"])
def test_a_wrong_shape_checkpoint_is_refused_and_nothing_is_loaded(trained, how):
    spec, run = trained
    data, _ = ckpt.load_latest(run.checkpoints)
    trainer = Trainer(spec)
    try:
        before = fresh_state(trainer)
        with pytest.raises(CheckpointError):
            trainer.load_state_dict(_tampered(data, how))
        after = fresh_state(trainer)
        assert before[1] == after[1]
        for key in before[0]:
            assert torch.equal(before[0][key], after[0][key]), key
        trainer.load_state_dict(data)  # the untouched checkpoint still loads into the same trainer
        assert trainer.global_step == 90
    finally:
        trainer.close()


def test_resume_from_a_wrong_shape_checkpoint_is_one_line_and_changes_nothing(trained, tmp_path):
    import shutil

    spec, run = trained
    copy = tmp_path / "copy"
    shutil.copytree(run.path, copy)
    latest = ckpt.step_checkpoints(copy / "checkpoints")[-1]
    data = ckpt.load(latest)
    torch.save(_tampered(data, "actor weight shape"), latest)
    before = {p.name: p.read_bytes() for p in copy.rglob("*") if p.is_file()}
    done = subprocess.run([sys.executable, "-m", "semx", "train", "--resume", str(copy), "--quiet"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        f"{latest}: checkpoint does not fit this run: ValueError: agent.actor."), done.stderr
    after = {p.name: p.read_bytes() for p in copy.rglob("*") if p.is_file()}
    assert after == before
