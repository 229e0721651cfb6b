"""Disk problems on a real file system: a small tmpfs, read-only or filled by the run's own
checkpoints (needs root and ``mount -t tmpfs``; skipped elsewhere; the same promises are tested
with simulated errors in ``test_reliability_runs.py``)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess

import pytest
import torch
import yaml
from typer.testing import CliRunner

from semx.training import checkpoints as ckpt
from semx.cli import app
from tests.helpers.specs import boxes_scene, tiny_env

torch.set_num_threads(1)


def _mount(path, options):
    return subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)],
                          capture_output=True, text=True).returncode == 0


@pytest.fixture
def tmpfs(tmp_path):
    """``mount(options)`` mounts a fresh tmpfs and returns its path; all are unmounted after."""
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("needs root and mount(8) for a tmpfs")
    mounted = []

    def mount(options):
        path = tmp_path / f"fs{len(mounted)}"
        path.mkdir()
        if not _mount(path, options):
            pytest.skip("mount -t tmpfs is not allowed here")
        mounted.append(path)
        return path

    yield mount
    for path in mounted:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def spec(tmp_path, **agent):
    data = {
        "seed": 2,
        "scene": boxes_scene(),
        "env": tiny_env(),
        "reward": {"layers": [{"name": "geometric"}]},
        # networks of about 2.3 MB per checkpoint: four of them do not fit in 8 MB
        "agent": {"actor_hidden": [256, 256], "critic_hidden": [256, 256], "batch_size": 8,
                  "learning_starts": 10, "buffer_size": 500, "torch_threads": 1, **agent},
        "curriculum": [{"name": "p", "weights": {"geometric": 1.0}, "steps": 200}],
        "train": {"checkpoint_every": 20, "keep_checkpoints": 3, "log_every": 20, "tensorboard": False},
    }
    path = tmp_path / "disk.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def train(*args):
    return CliRunner().invoke(app, ["train", *args, "--quiet"])


def test_a_read_only_output_folder_is_refused_before_training(tmp_path, tmpfs):
    folder = tmpfs("size=4m,ro")
    result = train(str(spec(tmp_path)), "--name", "ro", "--output-dir", str(folder / "runs"))
    assert result.exit_code == 2, result.output
    assert result.stderr.strip() == (f"{folder / 'runs' / 'ro'}: cannot write the run folder: "
                                     f"the file system is read-only ({folder})")
    assert not any(folder.iterdir())


def test_a_disk_too_small_for_the_run_is_refused_before_training(tmp_path, tmpfs):
    folder = tmpfs("size=1m")
    result = train(str(spec(tmp_path)), "--name", "small", "--output-dir", str(folder))
    assert result.exit_code == 2, result.output
    assert "only 1.0 MB free on" in result.stderr and "last checkpoint needs about 2." in result.stderr
    assert not any(folder.iterdir())


def test_a_disk_that_fills_up_stops_at_the_first_failed_write_and_keeps_the_earlier_checkpoints(tmp_path, tmpfs):
    folder = tmpfs("size=8m")
    result = train(str(spec(tmp_path)), "--name", "full", "--output-dir", str(folder))
    run = folder / "full"
    assert result.exit_code == 1, result.output
    lines = result.stderr.strip().splitlines()
    assert lines[0].startswith("warning: ") and "it will stop at the first one that does not fit" in lines[0]
    assert lines[1:] == [f"{run / 'checkpoints'}: cannot write the step-80 checkpoint: the disk is full "
                         "(No space left on device); the last one kept is step-000000060.pt"], result.stderr
    kept = [p.name for p in ckpt.step_checkpoints(run / "checkpoints")]
    assert kept == ["step-000000020.pt", "step-000000040.pt", "step-000000060.pt"]
    for name in kept:
        ckpt.load(run / "checkpoints" / name)
    assert not [p for p in (run / "checkpoints").iterdir() if p.name.startswith(".")]
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["status"] == "failed" and meta["error"] == "DiskError" and meta["global_step"] == 80

    assert subprocess.run(["mount", "-o", "remount,size=64m", str(folder)]).returncode == 0  # room again
    done = train("--resume", str(run))
    assert done.exit_code == 0, done.output
    assert "resuming" in done.stderr and "step-000000060.pt" in done.stderr
    final, _ = ckpt.load_latest(run / "checkpoints")
    assert final["counters"]["global_step"] == 200
    assert json.loads((run / "metadata.json").read_text())["status"] == "completed"
