"""What a run does when its training misbehaves: a NaN loss, a disk that refuses writes."""

from __future__ import annotations

import dataclasses
import errno
import os

import torch
from typer.testing import CliRunner

from semx.training import checkpoints as ckpt
from semx.cli import app
from semx.training.callbacks import run_callbacks
from semx.training.run_folder import RunFolder
from semx.spec import spec_from_mapping
from semx.training.trainer import Trainer

from tests.helpers.runs import cli_train, meta, spec_dict

torch.set_num_threads(1)



# -- 6. a NaN loss ---------------------------------------------------------------------------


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
