"""Evaluation on worker processes: the in-process records, failures as SemxError, Ctrl-C, --workers."""

from __future__ import annotations

import dataclasses
import json
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from semx.cli import app
from semx.errors import CheckpointError, SemxError, SpecError
from semx.evaluation.evaluator import EvalPlan, evaluate, quick_summary
from semx.evaluation.metrics import EpisodeRecord
from semx.evaluation.parallel import PolicyJob, WorkerError, parse_workers, resolve_eval_workers, run_parallel
from semx.spec import load_spec, spec_from_mapping

runner = CliRunner()
SCENES = ["boxes-01", "boxes-02"]
#: the only fields of a record that may differ between the in-process and the parallel run
TIMING = {"wall_s", "steps_per_s"}
SEMX = [sys.executable, "-m", "semx"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, tiny_quickstart) -> Path:
    tmp = tmp_path_factory.mktemp("evalpar")
    spec = tiny_quickstart(tmp)
    data = yaml.safe_load(spec.read_text())
    data["eval"] = {"scenes": "boxes-01,boxes-02,boxes-03", "episodes": 1, "max_steps": 12}
    spec.write_text(yaml.safe_dump(data))
    res = runner.invoke(app, ["train", str(spec), "--name", "tiny", "--output-dir", str(tmp / "runs"), "-q"])
    assert res.exit_code == 0, res.output
    return tmp / "runs" / "tiny"


def _evaluate(run_dir: Path, workers, progress=None):
    return evaluate(load_spec(run_dir / "spec.yaml"), run_dir=run_dir, phases=[1, 2, 3],
                    baselines=["random", "frontier"], scenes=SCENES, episodes=2, steps=15, workers=workers,
                    progress=progress)


def _assert_same_records(serial, parallel):
    assert len(parallel) == len(serial)
    for a, b in zip(serial, parallel):
        for f in dataclasses.fields(EpisodeRecord):
            if f.name not in TIMING:
                assert getattr(a, f.name) == getattr(b, f.name), (a.label, a.scene_id, a.episode, f.name)


def _no_workers_left(timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while mp.active_children() and time.monotonic() < deadline:
        time.sleep(0.05)
    return not mp.active_children()


def test_two_workers_give_the_in_process_records_field_by_field(run_dir):
    serial = _evaluate(run_dir, 0)
    events = []
    parallel = _evaluate(run_dir, 2, progress=events.append)
    assert len(serial.records) == 5 * 2 * 2
    _assert_same_records(serial.records, parallel.records)
    assert all(r.wall_s > 0 for r in parallel.records)
    # one top-down map per scene, the same arrays
    assert list(parallel.maps) == list(serial.maps) == SCENES
    for s in SCENES:
        a, b = serial.maps[s], parallel.maps[s]
        assert np.array_equal(a.occupancy, b.occupancy) and np.array_equal(a.reachable, b.reachable)
        assert (a.origin, a.cell_size, a.objects, a.outline) == (b.origin, b.cell_size, b.objects, b.outline)
    # progress: episodes done out of the total, never backwards, ending at the total
    done = [e.done for e in events]
    assert all(e.total == 20 for e in events) and done == sorted(done) and done[-1] == 20
    assert _no_workers_left()


def test_quick_summary_on_workers_writes_the_in_process_records(run_dir):
    def records():
        return [EpisodeRecord.from_json(json.loads(line))
                for line in (run_dir / "eval" / "episodes.jsonl").read_text().splitlines()]

    quick_summary(run_dir, workers=0)
    serial = records()
    table = quick_summary(run_dir, workers=2)
    _assert_same_records(serial, records())
    assert len(serial) == 5 * 3 and [r["label"] for r in table.rows][-2:] == ["random", "frontier"]


def test_auto_runs_small_evaluations_in_process_and_numbers_are_checked(monkeypatch):
    from semx.evaluation import parallel

    monkeypatch.setattr(parallel, "_in_a_worker", lambda: False)
    # the quickstart's own closing evaluation (5 rows × 32 rooms × 100 steps) gets one worker per core
    assert resolve_eval_workers("auto", 160, 16_000, cpus=2) == 2
    assert resolve_eval_workers("auto", 20, 300, cpus=2) == 0  # a test-sized evaluation: not worth a worker
    assert resolve_eval_workers("auto", 160, 16_000, cpus=1) == 0
    assert resolve_eval_workers("auto", 160, 16_000, cpus=64) == 16
    assert resolve_eval_workers(3, 2, 10) == 2 and resolve_eval_workers(0, 50, 10**6) == 0
    # inside a worker (an ablation trial's process, a Ray task) auto stays in-process; a number is kept
    monkeypatch.setattr(parallel, "_in_a_worker", lambda: True)
    assert resolve_eval_workers("auto", 160, 16_000, cpus=2) == 0 and resolve_eval_workers(2, 160, 16_000) == 2
    # a daemonic process (an ablation trial's local worker) may not start processes: in-process always
    monkeypatch.setattr(mp.current_process(), "daemon", True)
    assert resolve_eval_workers(2, 160, 16_000) == 0
    monkeypatch.undo()
    assert parse_workers(" Auto ") == "auto" and parse_workers("4") == 4
    for bad in ("many", "-1", "65", "2.5", True, -3):
        with pytest.raises(SemxError, match="^--workers: must be a whole number from 0 to 64 or 'auto'"):
            parse_workers(bad)


def test_eval_workers_in_the_spec_is_a_count_or_auto(tiny_spec_dict):
    assert spec_from_mapping(tiny_spec_dict).eval.workers == "auto"
    assert spec_from_mapping({**tiny_spec_dict, "eval": {"workers": 3}}).eval.workers == 3
    for bad in (-1, 65, "lots", 1.5):
        with pytest.raises(SpecError, match="eval.workers"):
            spec_from_mapping({**tiny_spec_dict, "eval": {"workers": bad}})


@pytest.mark.parametrize("value", ["many", "-1"])
def test_a_bad_workers_option_is_one_line_and_exit_2(value, run_dir):
    res = runner.invoke(app, ["eval", str(run_dir), "--workers", value, "-q"])
    assert res.exit_code == 2
    assert res.output.strip().splitlines() == [
        f"--workers: must be a whole number from 0 to 64 or 'auto', not '{value}'"]


def _baseline_plan(scenes):
    return EvalPlan(list(scenes), 1, 5, 1000, 3.0)


def test_a_missing_checkpoint_in_a_worker_is_a_semx_error(run_dir):
    spec = load_spec(run_dir / "spec.yaml")
    jobs = [PolicyJob("Phase 9 (none)", 9, None, dict(spec.curriculum[0].weights))]
    t0 = time.monotonic()
    with pytest.raises(CheckpointError, match="no checkpoint for phase 9"):
        run_parallel(spec, run_dir, jobs, _baseline_plan(SCENES), 2)
    assert time.monotonic() - t0 < 300
    assert _no_workers_left()


def test_a_bad_scene_in_a_worker_is_a_semx_error_and_stops_the_other_workers(run_dir):
    spec = load_spec(run_dir / "spec.yaml")
    jobs = [PolicyJob("random", None, "random", dict(spec.curriculum[-1].weights))]
    with pytest.raises(SemxError, match="boxes-99"):
        run_parallel(spec, run_dir, jobs, _baseline_plan(["boxes-01", "boxes-99", "boxes-02"]), 2)
    assert _no_workers_left()


def test_a_worker_that_dies_is_a_worker_error_not_a_hang(run_dir):
    spec = load_spec(run_dir / "spec.yaml")
    jobs = [PolicyJob("random", None, "random", dict(spec.curriculum[-1].weights))]
    killed = []

    def kill_one(event):
        if not killed and mp.active_children():
            victim = mp.active_children()[0]
            os.kill(victim.pid, signal.SIGKILL)
            killed.append(victim.pid)

    with pytest.raises(WorkerError, match=r"eval worker \d stopped \(exit code -9\)"):
        run_parallel(spec, run_dir, jobs, _baseline_plan(SCENES), 2, progress=kill_one)
    assert killed and _no_workers_left()


def _group(pgid: int, workers_only: bool = False) -> list[int]:
    """Pids of the live processes in process group ``pgid`` (zombies excluded); with
    ``workers_only``, only multiprocessing's spawned workers."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
                cmdline = Path(f"/proc/{entry}/cmdline").read_bytes()
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()
            if fields[0] != "Z" and int(fields[2]) == pgid and (not workers_only or b"spawn_main" in cmdline):
                out.append(int(entry))
    return out


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads processes from /proc")
def test_ctrl_c_stops_the_workers_and_keeps_the_records_written_before(run_dir, tmp_path):
    out = tmp_path / "eval"
    res = runner.invoke(app, ["eval", str(run_dir), "--scenes", "boxes-01", "--episodes", "1", "--steps", "5",
                              "--policy", "random", "--workers", "0", "--out", str(out), "-q"])
    assert res.exit_code == 0, res.output
    before = (out / "episodes.jsonl").read_bytes()
    proc = subprocess.Popen([*SEMX, "eval", str(run_dir), "--scenes", "boxes-01,boxes-02", "--episodes", "400",
                             "--steps", "50", "--policy", "random,frontier", "--workers", "2", "--out", str(out),
                             "-q"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 300  # generous: a loaded machine starts workers slowly
        while len(_group(proc.pid, workers_only=True)) < 2:
            assert time.monotonic() < deadline and proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        time.sleep(2.0)  # into the episodes
        assert proc.poll() is None
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C at a terminal does: the whole group
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "stopped by Ctrl-C" in err and "Traceback" not in err
    deadline = time.monotonic() + 15
    while _group(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _group(proc.pid) == []  # no orphaned worker
    assert (out / "episodes.jsonl").read_bytes() == before
    assert not list(out.glob("*.partial"))
