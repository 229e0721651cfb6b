"""A grid trial cut short continues from its checkpoint (local workers; Ray where the worker sees
the grid's folder), and one that cannot continue starts again and says why."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from semx.ablation import expand, load_grid, run_ablation
from semx.ablation.ray_executor import ray_trial
from semx.ablation.store import GridStore
from semx.training.events import Callback
from tests.ablation.test_ablation import BASE, write_grid

GRID = {"base": "base.yaml", "axes": {"env.state_size": [8]}, "seeds": 1,
        "eval": {"scenes": "test", "episodes": 1, "max_steps": 20}}


class StopAt(Callback):
    def __init__(self, step: int):
        self.step = step

    def on_step(self, trainer, event):
        return trainer.global_step < self.step


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    base = {**BASE, "train": {**BASE["train"], "checkpoint_every": 50}}
    path = write_grid(tmp_path_factory.mktemp("resume"), GRID, base)
    trial = expand(load_grid(path))[0].trials[0]
    reference = run_ablation(path, executor="local", workers=1, output_dir=path.parent / "reference")
    return path, trial, reference


def records(path: Path) -> list[dict]:
    """The episode records, timing fields aside."""
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    return [{k: v for k, v in r.items() if k not in ("wall_s", "steps_per_s")} for r in rows]


def cut_short(trial, out: Path, at: int = 130) -> Path:
    """What a stop or a dead worker leaves: the trial's run, interrupted at step ``at``."""
    import semx

    run = semx.train(trial.spec, name=trial.key, output_dir=out / "runs", callbacks=[StopAt(at)],
                     handle_signals=False)
    assert run.global_step == at and json.loads((run.path / "metadata.json").read_text())["status"] == "interrupted"
    return run.path


def test_a_trial_cut_short_continues_from_its_checkpoint_to_the_same_result(grid, tmp_path):
    path, trial, reference = grid
    cut_short(trial, tmp_path)
    result = run_ablation(path, executor="local", workers=1, output_dir=tmp_path)
    rec = result.results[trial.key]
    assert rec["status"] == "completed" and rec["resumed_step"] >= 100 and rec["resumed_from"].startswith("step-")
    assert "restarted" not in rec
    want = reference.results[trial.key]
    assert rec["summary"] == want["summary"] and rec["global_step"] == want["global_step"] == 200
    got_eval = records(tmp_path / "runs" / trial.key / "eval" / "episodes.jsonl")
    assert got_eval == records(path.parent / "reference" / "runs" / trial.key / "eval" / "episodes.jsonl")
    assert got_eval and got_eval[0]["trace"]


def test_a_folder_of_another_spec_is_cleared_and_the_trial_says_it_started_again(grid, tmp_path):
    path, trial, reference = grid
    run = cut_short(trial, tmp_path, at=60)
    meta = json.loads((run / "metadata.json").read_text())
    (run / "metadata.json").write_text(json.dumps({**meta, "spec_hash": "0123456789abcdef"}))
    rec = run_ablation(path, executor="local", workers=1, output_dir=tmp_path).results[trial.key]
    assert rec["status"] == "completed" and "resumed_from" not in rec
    assert "its run is of another spec (0123456789abcdef" in rec["restarted"]
    assert rec["summary"] == reference.results[trial.key]["summary"]


def fake_trial(spec_data, run_dir, threads):
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "where.txt").write_text(str(run_dir))
    return {"ran_in": str(run_dir)}


def test_a_ray_task_runs_in_the_grid_folder_only_where_it_reads_the_drivers_token(tmp_path):
    store = GridStore(tmp_path / "grid")
    reach = store.reach_probe()
    shared = store.run_dir("k1")
    seen = ray_trial(fake_trial, {}, "k1", 1, str(shared), reach)
    assert seen == {"ok": True, "result": {"ran_in": str(shared)}, "shared": True}
    assert (shared / "where.txt").is_file()
    # another machine: the same path does not hold the driver's token (or does not exist)
    for other in ((reach[0], "not-the-token"), (str(tmp_path / "elsewhere" / ".reach"), reach[1]), None):
        away = ray_trial(fake_trial, {}, "k2", 1, str(store.run_dir("k2")), other)
        assert "shared" not in away and away["result"]["ran_in"] != str(store.run_dir("k2"))
        assert away["files"] == {"where.txt": away["result"]["ran_in"].encode()}
    assert not store.run_dir("k2").exists()


@pytest.mark.slow
def test_ray_on_this_machine_continues_a_trial_cut_short(grid, tmp_path):
    pytest.importorskip("ray")
    path, trial, reference = grid
    cut_short(trial, tmp_path)
    rec = run_ablation(path, executor="ray", workers=1, output_dir=tmp_path).results[trial.key]
    assert rec["status"] == "completed" and rec["resumed_from"].startswith("step-")
    assert rec["summary"] == reference.results[trial.key]["summary"]


def semx_train_cut(spec, out: Path, name: str, at: int) -> Path:
    import semx

    return semx.train(spec, name=name, output_dir=out, callbacks=[StopAt(at)], handle_signals=False).path


@pytest.mark.parametrize("algo", ["dqn", "ppo", "maskable-ppo", "qrdqn"])
def test_each_learner_trains_the_curriculum_evaluates_and_continues_from_a_checkpoint(tmp_path, algo):
    """``agent.algo: dqn | ppo | maskable-ppo | qrdqn`` through the same trial: the curriculum with
    the query mask, losses in the metrics, checkpoints, evaluation, and a stopped run continued to
    the same records."""
    if algo != "dqn":
        pytest.importorskip("sb3_contrib")
    from semx.ablation.trial import train_and_evaluate
    from semx.spec import spec_from_mapping

    agent = {**BASE["agent"], "algo": algo, "quantiles": 8, "ppo": {"n_steps": 32, "batch_size": 16, "n_epochs": 2,
                                                                    "hidden": [16]}}
    data = {**BASE, "agent": agent, "train": {**BASE["train"], "checkpoint_every": 50},
            "env": {**BASE.get("env", {}), "mask_query": True},
            "eval": {"scenes": "test", "episodes": 1, "max_steps": 20}}
    spec = spec_from_mapping(data)
    ref = train_and_evaluate(spec.model_dump(mode="json"), tmp_path / "runs" / "whole")
    assert ref["global_step"] == 200 and ref["summary"]["episodes"] >= 1
    rows = [json.loads(line) for line in (tmp_path / "runs" / "whole" / "metrics.jsonl").read_text().splitlines()]
    losses = [r["losses/critic"] for r in rows if "losses/critic" in r]
    assert losses and all(np.isfinite(losses))
    assert any("losses/actor" in r for r in rows) == algo.endswith("ppo")  # the DQNs have no actor
    # cut where an episode ends (25 steps each): a resumed run starts a new episode, so only
    # there can it retrace the uninterrupted run step for step
    cut = semx_train_cut(spec, tmp_path / "runs", "cut", at=125)
    again = train_and_evaluate(spec.model_dump(mode="json"), cut)
    assert again["resumed_from"] == "step-000000125.pt" and again["summary"] == ref["summary"]
