"""A small test-boxes run spec and the CLI run it goes through, for the tests of what a run does
when its parts misbehave (``test_reliability_runs.py`` in each part's folder)."""

from __future__ import annotations

import json

import yaml
from typer.testing import CliRunner

from semx.cli import app
from tests.helpers.specs import boxes_scene, tiny_env


def spec_dict(steps=80, layers=None, weights=None, vlm=None, **train):
    data = {
        "seed": 3,
        "scene": boxes_scene(),
        "env": tiny_env(),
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
