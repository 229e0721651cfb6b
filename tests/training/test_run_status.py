"""A run whose inputs were broken ends ``degraded``, not ``completed``: a VLM server that fails
every request (a real loopback server), frames with NaN depth and no segmentation; the status in
metadata.json, ``semx.train``'s Run, ``semx train``'s exit code 3, ``--resume``, ``semx report``,
``semx ablate`` (degraded trials left out of Table 3), and bad values of the two limits."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
import yaml
from typer.testing import CliRunner

from semx.ablation import expand, grid_from_mapping, load_grid
from semx.ablation.table import table3
from semx.cli import app
from semx.spec import spec_from_mapping
from semx.training.events import Callback, TrainResult
from semx.training.health import degraded_reason

from tests.helpers.chat_server import ChatServer
from tests.helpers.specs import boxes_scene, tiny_env

torch.set_num_threads(1)
runner = CliRunner()

DOWN = {"status": 503, "json": {"error": {"message": "the server is down"}}}
GOOD = {"content": '{"score": 0.5, "reason": "a doorway"}'}


def spec_dict(url=None, phases=None, share=None, layers=None):
    """A tiny run: test-boxes at 64×48, random actions only (no updates), one 80-step phase
    weighting the semantic layer, so the VLM is asked on every VLM-Query action."""
    data = {
        "seed": 3,
        "scene": boxes_scene(),
        "env": tiny_env(),
        "reward": {"layers": layers or [{"name": "semantic"}]},
        "agent": {"actor_hidden": [16], "critic_hidden": [16], "batch_size": 8, "learning_starts": 100_000,
                  "buffer_size": 500, "torch_threads": 1},
        "curriculum": phases or [{"name": "p", "weights": {"semantic": 1.0}, "steps": 80}],
        "train": {"checkpoint_every": 40, "keep_checkpoints": 3, "log_every": 20, "tensorboard": False},
    }
    if url is not None:
        data["vlm"] = {"plugin": "openai", "params": {"base_url": url, "api_key_env": None, "max_retries": 0,
                                                      "timeout_s": 5.0, "price_input_per_mtok": 0,
                                                      "price_output_per_mtok": 0}}
        if share is not None:
            data["vlm"]["max_failure_share"] = share
    return data


def cli_train(tmp_path, data, name="r"):
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    result = runner.invoke(app, ["train", str(path), "--name", name, "--output-dir", str(tmp_path / "out"), "--quiet"])
    return result, tmp_path / "out" / name


def meta(run):
    return json.loads((run / "metadata.json").read_text())


def degraded_lines(result):
    return [line for line in result.stderr.splitlines() if line.startswith("degraded:")]


# -- the verdict, on counts -------------------------------------------------------------------


def fake_trainer(spec, queries=0, failed=0, depth=0, seg=0, frames=100, budget=0):
    errors = {k: v for k, v in (("http_503", failed), ("budget", budget)) if v}
    health = {"vlm_queries": queries + budget, "vlm_failures": failed + budget, "vlm_internal_errors": 0,
              "vlm_errors": errors, "frames": frames,
              "depth_nonfinite_frames": depth, "depth_nonfinite_pixels": 6 * depth, "seg_replaced": seg}
    return SimpleNamespace(spec=spec, collector=SimpleNamespace(health=health))


def test_the_verdict_flags_only_shares_above_the_limits():
    spec = spec_from_mapping({})
    assert degraded_reason(spec, fake_trainer(spec)) is None  # nothing asked: nothing failed
    assert degraded_reason(spec, fake_trainer(spec, queries=10, failed=5)) is None  # 50 % is not above 0.5
    assert degraded_reason(spec, fake_trainer(spec, queries=10, failed=6)) == (
        "vlm: 6 of 10 queries failed (60 %), above vlm.max_failure_share 0.5 (http_503 6)")
    assert degraded_reason(spec, fake_trainer(spec, depth=50, seg=50)) is None
    # queries the budget refused were not asked: 2 of 3 asked failed, 100 more were refused
    assert degraded_reason(spec, fake_trainer(spec, queries=3, failed=1, budget=100)) is None
    assert degraded_reason(spec, fake_trainer(spec, queries=3, failed=2, budget=100)) == (
        "vlm: 2 of 3 queries failed (66.7 %), above vlm.max_failure_share 0.5 (http_503 2)")
    assert degraded_reason(spec, fake_trainer(spec, budget=100)) is None
    # more repairs than frames counted: a checkpoint of before frames were counted, not judged
    assert degraded_reason(spec, fake_trainer(spec, depth=60, frames=40)) is None
    assert degraded_reason(spec, fake_trainer(spec, queries=3, failed=3, depth=51, seg=100)) == (
        "vlm: 3 of 3 queries failed (100 %), above vlm.max_failure_share 0.5 (http_503 3); "
        "scene: 51 of 100 frames had NaN or infinite depth (51 %), above scene.max_repaired_share 0.5; "
        "scene: 100 of 100 frames had no usable segmentation (100 %), above scene.max_repaired_share 0.5")
    strict = spec_from_mapping({"vlm": {"max_failure_share": 0}, "scene": {"max_repaired_share": 0.0}})
    assert degraded_reason(strict, fake_trainer(strict, queries=300, failed=1, depth=1)) == (
        "vlm: 1 of 300 queries failed (0.3 %), above vlm.max_failure_share 0 (http_503 1); "
        "scene: 1 of 100 frames had NaN or infinite depth (1 %), above scene.max_repaired_share 0")
    lenient = spec_from_mapping({"vlm": {"max_failure_share": 1}, "scene": {"max_repaired_share": 1}})
    assert degraded_reason(lenient, fake_trainer(lenient, queries=9, failed=9, depth=100, seg=100)) is None


def test_train_result_status():
    def result(**kw):
        return TrainResult(**{"global_step": 1, "phase_index": 1, "completed": True, "interrupted": False,
                              "episodes": 1, "wall_s": 0.1, **kw})

    assert result().status == "completed"
    assert result(degraded_reason="vlm: ...").status == "degraded"
    assert result(completed=False, interrupted=True, degraded_reason="vlm: ...").status == "interrupted"
    assert result(completed=False, interrupted=True, error="NaN loss").status == "failed"


# -- semx train ---------------------------------------------------------------------------------


def test_a_run_whose_every_vlm_query_fails_ends_degraded_with_exit_code_3(tmp_path):
    with ChatServer([DOWN]) as srv:
        result, run = cli_train(tmp_path, spec_dict(srv.base_url))
        requests = srv.count
        assert result.exit_code == 3, result.output
        m = meta(run)
        n = m["vlm_failures"]["queries"]
        assert n == m["vlm_failures"]["failed"] == requests >= 10
        reason = f"vlm: {n} of {n} queries failed (100 %), above vlm.max_failure_share 0.5 (http_503 {n})"
        assert (m["status"], m["degraded_reason"], m["global_step"]) == ("degraded", reason, 80)
        assert degraded_lines(result) == [result.stderr.splitlines()[-1]]  # one line, the last one
        assert degraded_lines(result)[0].startswith(f"degraded: {reason}; the run is marked degraded in "
                                                    f"{run / 'metadata.json'} (exit code 3)")
        assert "trained 80 steps" in result.stdout and f"run folder: {run}" in result.stdout
        # the two warnings of before are still there
        assert sum(line.startswith("warning:") for line in result.stderr.splitlines()) == 2

        # --resume of the finished run trains nothing and says so again
        again = runner.invoke(app, ["train", "--resume", str(run), "--quiet"])
        assert again.exit_code == 3, again.output
        assert "all 1 phases are already trained" in again.stdout
        assert degraded_lines(again) == [degraded_lines(result)[0]] and srv.count == requests
        assert meta(run)["status"] == "degraded"

    report = runner.invoke(app, ["report", str(run)])
    assert report.exit_code == 0, report.output
    text = (run / "report.md").read_text()
    assert f"status: degraded ({reason})." in text and f"- **degraded_reason**: {reason}\n" in text


def test_a_run_below_the_share_stays_completed(tmp_path):
    with ChatServer([DOWN, GOOD, GOOD], cycle=True) as srv:  # a third of the requests fail
        result, run = cli_train(tmp_path, spec_dict(srv.base_url))
    assert result.exit_code == 0, result.output
    m = meta(run)
    n, failed = m["vlm_failures"]["queries"], m["vlm_failures"]["failed"]
    assert n >= 10 and 0 < failed <= n / 2 and m["vlm_failures"]["by_error"] == {"http_503": failed}
    assert m["status"] == "completed" and "degraded_reason" not in m
    assert not degraded_lines(result)


@pytest.mark.parametrize("share, status", [(None, "degraded"), (1.0, "completed")])
def test_semx_train_returns_the_run_with_its_status(tmp_path, share, status):
    import semx

    with ChatServer([DOWN]) as srv:
        spec = spec_from_mapping({**spec_dict(srv.base_url, share=share), "output_dir": str(tmp_path)})
        run = semx.train(spec, name="lib")
    assert run.result is not None and run.result.completed
    assert (run.result.status, run.folder.status, meta(run.path)["status"]) == (status, status, status)
    if status == "degraded":
        assert run.result.degraded_reason == meta(run.path)["degraded_reason"]
        assert run.result.degraded_reason.startswith("vlm: ") and "(100 %)" in run.result.degraded_reason
    else:  # 1 never flags a run
        assert run.result.degraded_reason is None and "degraded_reason" not in meta(run.path)


class _StopAt(Callback):
    """Stops the run at ``step``; reads metadata.json at each phase end."""

    def __init__(self, run_dir: Path, step: int):
        self.run_dir, self.step, self.at_phase_end = run_dir, step, []

    def on_phase_end(self, trainer, phase_index):
        self.at_phase_end.append(meta(self.run_dir))

    def on_step(self, trainer, event):
        return event.global_step < self.step


def test_an_interrupted_run_records_the_verdict_and_resume_judges_the_merged_counts(tmp_path):
    import semx

    phases = [{"name": "a", "weights": {"semantic": 1.0}, "steps": 40},
              {"name": "b", "weights": {"semantic": 1.0}, "steps": 200}]
    with ChatServer([DOWN]) as srv:
        spec = spec_from_mapping({**spec_dict(srv.base_url, phases=phases), "output_dir": str(tmp_path)})
        stop = _StopAt(tmp_path / "int", 50)
        run = semx.train(spec, name="int", callbacks=[stop])
        first = srv.count
        # at the end of phase 1 metadata.json already holds the counts and the verdict so far
        (at_end_of_1,) = stop.at_phase_end
        assert at_end_of_1["status"] == "running" and at_end_of_1["phases_completed"] == 1
        assert at_end_of_1["degraded_reason"].startswith("vlm: ")
        assert at_end_of_1["vlm_failures"]["failed"] == at_end_of_1["vlm_failures"]["queries"] > 0
        m = meta(run.path)
        assert run.result.status == "interrupted" and m["status"] == "interrupted"
        assert m["degraded_reason"] == f"vlm: {first} of {first} queries failed (100 %), above " \
                                       f"vlm.max_failure_share 0.5 (http_503 {first})"

        srv.script[:] = [GOOD]  # the server is back: the rest of the run gets answers
        resumed = runner.invoke(app, ["train", "--resume", str(run.path), "--quiet"])
        assert resumed.exit_code == 0, resumed.output
    m = meta(run.path)
    n, failed = m["vlm_failures"]["queries"], m["vlm_failures"]["failed"]
    assert (n, failed) == (srv.count, first)  # both sessions' queries, one request each
    assert failed <= n / 2 and m["status"] == "completed" and "degraded_reason" not in m
    assert m["global_step"] == 240 and not degraded_lines(resumed)


def _broken_frames(monkeypatch):
    """Every frame of test-boxes has NaN depth pixels and no segmentation."""
    from semx.scenes.world import BulletWorld

    real = BulletWorld.frame

    def frame(self, *a, **k):
        f = real(self, *a, **k)
        depth = f.depth.copy()
        depth[0, :3] = np.nan
        return dataclasses.replace(f, depth=depth, seg=np.zeros((0, 0), dtype=np.int32))

    monkeypatch.setattr(BulletWorld, "frame", frame)


def test_broken_frames_above_scene_max_repaired_share_degrade_the_run(tmp_path, monkeypatch):
    _broken_frames(monkeypatch)
    result, run = cli_train(tmp_path, spec_dict(layers=[{"name": "geometric"}],
                                                phases=[{"name": "p", "weights": {"geometric": 1.0}, "steps": 80}]))
    assert result.exit_code == 3, result.output
    m = meta(run)
    obs = m["observations"]
    frames = obs["frames"]  # each reset and each step that was not a query (it shows the last frame)
    assert m["episodes"] < frames < 80 + m["episodes"]
    assert obs["depth_nonfinite_frames"] == obs["seg_replaced"] == frames
    assert m["status"] == "degraded" and m["degraded_reason"] == (
        f"scene: {frames} of {frames} frames had NaN or infinite depth (100 %), above scene.max_repaired_share "
        f"0.5; scene: {frames} of {frames} frames had no usable segmentation (100 %), above "
        "scene.max_repaired_share 0.5")
    assert len(degraded_lines(result)) == 1


# -- bad limits ---------------------------------------------------------------------------------


@pytest.mark.parametrize("command", ["validate", "train"])
@pytest.mark.parametrize("field, value, message", [
    ("vlm.max_failure_share", "-0.1", "Input should be greater than or equal to 0"),
    ("vlm.max_failure_share", "true", "expected a number, not a boolean (true)"),
    ("scene.max_repaired_share", "1.5", "Input should be less than or equal to 1"),
    ("scene.max_repaired_share", "true", "expected a number, not a boolean (true)"),
])
def test_a_bad_limit_is_one_problem_line_and_exit_2(tmp_path, command, field, value, message):
    section, key = field.split(".")
    path = tmp_path / "bad.yaml"
    path.write_text(f"{section}:\n  {key}: {value}\n")
    out = tmp_path / "out"
    args = [command, str(path)] + (["--output-dir", str(out), "--quiet"] if command == "train" else [])
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    (line,) = result.stderr.splitlines()
    assert line.startswith(f"{path}: {field}: {message}")
    assert not out.exists()


# -- semx ablate --------------------------------------------------------------------------------


def _grid(tmp_path, url):
    """Two cells, one seed: the scene oracle (healthy), and a VLM server that fails every request."""
    base = spec_dict(url, phases=[{"name": "p", "weights": {"semantic": 1.0}, "steps": 60}])
    base["env"]["max_steps"] = 20
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(base))
    grid = {"base": "base.yaml", "seeds": 1, "eval": {"scenes": "test", "episodes": 1, "max_steps": 10},
            "axes": {"vlm": {"oracle": {"vlm": {"plugin": "scene-oracle", "params": {}}, "info": "healthy"},
                             "down": {"info": "server down"}}}}
    path = tmp_path / "grid.yaml"
    path.write_text(yaml.safe_dump(grid, sort_keys=False))
    return path


def test_ablate_records_a_degraded_trial_leaves_it_out_of_table_3_and_exits_3(tmp_path):
    with ChatServer([DOWN]) as srv:
        path = _grid(tmp_path, srv.base_url)
        out = tmp_path / "grid-out"
        args = ["ablate", str(path), "-o", str(out), "--workers", "1", "--quiet"]
        first = runner.invoke(app, args)
        assert first.exit_code == 3, first.output
        healthy, down = (t.key for c in expand(load_grid(path)) for t in c.trials)
        result = json.loads((out / "runs" / down / "result.json").read_text())
        assert result["status"] == "degraded" and result["degraded_reason"].startswith("vlm: ")
        assert "(100 %), above vlm.max_failure_share 0.5" in result["degraded_reason"]
        assert json.loads((out / "runs" / down / "metadata.json").read_text())["status"] == "degraded"
        assert json.loads((out / "runs" / healthy / "result.json").read_text())["status"] == "completed"
        assert "degraded_reason" not in json.loads((out / "runs" / healthy / "result.json").read_text())
        rows = json.loads((out / "table3.json").read_text())["rows"]
        assert rows[0]["seeds"] == "1" and set(rows[0]["max_pl"]) == {"mean", "ci95", "n"}
        assert (rows[1]["seeds"], rows[1]["max_pl"]) == ("0/1 (1 degraded)", "degraded")
        assert "1 degraded trial(s)" in (out / "table3.md").read_text()
        lines = first.stderr.splitlines()
        assert lines[0].startswith(f"degraded: cell 2 (vlm=down) seed 3: {result['degraded_reason']}")
        assert lines[-1].startswith("1 trial(s) degraded (trained on broken inputs), left out of Table 3")

        # --include-degraded keeps it and counts it: nothing is trained again
        kept = runner.invoke(app, args + ["--include-degraded"])
        assert kept.exit_code == 3, kept.output
        assert "trained 0 trial(s), 2 already done" in kept.stdout
        rows = json.loads((out / "table3.json").read_text())["rows"]
        assert rows[1]["seeds"] == "1 (1 degraded, included)" and set(rows[1]["max_pl"]) == {"mean", "ci95", "n"}

        # without it, the next run trains the degraded trial again (here: degraded again)
        plan = runner.invoke(app, ["ablate", str(path), "-o", str(out), "--dry-run"])
        assert plan.exit_code == 0 and "1 degraded" in plan.stdout
        again = runner.invoke(app, args)
        assert again.exit_code == 3 and "trained 1 trial(s), 1 already done" in again.stdout, again.output


def test_table3_leaves_degraded_trials_out_unless_asked():
    base = spec_dict(phases=[{"name": "p", "weights": {"semantic": 1.0}, "steps": 60}])
    cells = expand(grid_from_mapping({"base": base, "seeds": 2, "axes": {"env.state_size": [8, 16]}}, "g.yaml"))
    results = {}
    for cell in cells:
        for i, t in enumerate(cell.trials):
            results[t.key] = {"status": "completed", "summary": {"max_pl": 1.0 + i, "tdo": None, "tdc": 0.0}}
    a, b = cells[1].trials
    results[a.key] = {**results[a.key], "status": "degraded", "degraded_reason": "vlm: ..."}
    results[b.key] = {"status": "failed", "error": "RuntimeError: x"}
    t = table3(cells, results)
    assert t.rows[0]["seeds"] == "2" and t.rows[1]["seeds"] == "0/2 (1 failed; 1 degraded)"
    assert t.rows[1]["max_pl"] == "failed" and "1 degraded trial(s)" in t.note and "left out" in t.note
    t = table3(cells, results, include_degraded=True)
    assert t.rows[1]["seeds"] == "1/2 (1 failed; 1 degraded, included)" and t.rows[1]["max_pl"].mean == 1.0
    assert "are included" in t.note
