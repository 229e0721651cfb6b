"""``train.val_every``: the periodic val evaluation logs, keeps the best checkpoint, films, and
changes nothing the training run does."""

from __future__ import annotations

import io
import json

import pytest
import torch
from PIL import Image

from semx.training import checkpoints as ckpt
from tests.helpers.runs import cli_train, records, spec_dict


def _spec(**train):
    data = spec_dict(steps=120, layers=[{"name": "geometric"}], weights={"geometric": 1.0}, **train)
    data["agent"]["learning_starts"] = 40  # updates run, so the agent changes between evaluations
    data["curriculum"].append({"name": "q", "weights": {"geometric": 1.0}, "steps": 60})
    data["eval"] = {"max_steps": 8}
    return data


def _training_records(run):
    return [{k: v for k, v in r.items() if k not in ("wall_s", "steps_per_s", "time_s", "sps", "elapsed_s")}
            for r in records(run) if r.get("type") in ("episode", "phase_start")]


def test_the_val_evaluation_logs_keeps_the_best_and_changes_nothing(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    res, plain = cli_train(tmp_path / "a", _spec())
    assert res.exit_code == 0, res.output
    res, with_val = cli_train(tmp_path / "b", _spec(val_every=50, val_video=True))
    assert res.exit_code == 0, res.output
    # the training is the same run: its episodes, and its final networks
    assert _training_records(with_val) == _training_records(plain)
    a = ckpt.load(ckpt.phase_checkpoints(plain / "checkpoints")[2])
    b = ckpt.load(ckpt.phase_checkpoints(with_val / "checkpoints")[2])
    for name, tensor in a["agent"]["actor"].items():
        assert torch.equal(tensor, b["agent"]["actor"][name]), name
    # phase 1: steps 50 and 100, then its end (120); phase 2: step 50 of it (170), then its end (180)
    vals = [r for r in records(with_val) if r.get("type") == "val"]
    assert [(r["step"], r["phase"]) for r in vals] == [(50, 0), (100, 0), (120, 0), (170, 1), (180, 1)]
    assert all(0.0 <= r["coverage"] <= 1.0 and r["measure"] == "coverage" and r["episodes"] >= 1 for r in vals)
    best = json.loads((with_val / "checkpoints" / "best.json").read_text())
    for phase, rows in (("1", vals[:3]), ("2", vals[3:])):
        top = max(rows, key=lambda r: r["coverage"])
        assert best[phase]["value"] == top["coverage"] and best[phase]["step"] == top["step"]
        saved = ckpt.load(with_val / "checkpoints" / f"best-phase-{phase}.pt")
        assert saved["phase"]["step"] == top["step"] and saved["phase"]["best_of"] == "coverage"
    videos = sorted(p.name for p in (with_val / "val").iterdir())
    assert videos == [f"phase-{k}-step-{s:09d}.webm" for s, k in ((50, 1), (100, 1), (120, 1), (170, 2), (180, 2))]
    assert not (plain / "val").exists() and not (plain / "checkpoints" / "best.json").exists()


def test_the_val_video_and_scalars_reach_tensorboard(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    spec = _spec(val_every=100, val_video=True, tensorboard=True)
    spec["curriculum"] = spec["curriculum"][:1]
    res, run = cli_train(tmp_path, spec)
    assert res.exit_code == 0, res.output
    acc = EventAccumulator(str(run / "tb"), size_guidance={"images": 0})
    acc.Reload()
    vals = [r for r in records(run) if r.get("type") == "val"]
    assert [e.step for e in acc.Scalars("val/coverage")] == [r["step"] for r in vals] == [100, 120]
    assert [e.value for e in acc.Scalars("val/coverage")] == pytest.approx([r["coverage"] for r in vals], rel=1e-6)
    images = acc.Images("val/video")
    assert [e.step for e in images] == [100, 120]
    for e in images:
        assert e.encoded_image_string[:6] == b"GIF89a" and 0 < e.width <= 480 and e.height > 0
        gif = Image.open(io.BytesIO(e.encoded_image_string))
        assert gif.n_frames == 9 and gif.size == (e.width, e.height)  # the start frame and 8 steps
