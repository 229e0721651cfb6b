"""End to end: train a tiny quickstart, evaluate its phases and the baselines, check the outputs."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from semx.cli import app
from semx.evaluation.metrics import path_length

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()

SCENES = "boxes-01,boxes-02"
STEP = 0.25


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, tiny_quickstart) -> Path:
    tmp = tmp_path_factory.mktemp("eval")
    spec = tiny_quickstart(tmp)
    data = yaml.safe_load(spec.read_text())
    data["eval"] = {"scenes": "test", "episodes": 1, "max_steps": 15}
    spec.write_text(yaml.safe_dump(data))
    res = runner.invoke(app, ["train", str(spec), "--name", "tiny", "--output-dir", str(tmp / "runs"), "-q"])
    assert res.exit_code == 0, res.output
    run = tmp / "runs" / "tiny"
    assert sorted(p.name for p in (run / "checkpoints").glob("phase-*.pt")) == ["phase-1.pt", "phase-2.pt", "phase-3.pt"]
    return run


@pytest.fixture(scope="module")
def evaluated(run_dir: Path) -> Path:
    res = runner.invoke(app, ["eval", str(run_dir), "--scenes", SCENES, "--episodes", "2", "--steps", "15",
                              "--policy", "agent,random,frontier", "--quiet"])
    assert res.exit_code == 0, res.output
    return run_dir / "eval"


def _csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_table1_has_the_paper_columns_and_one_row_per_phase_and_baseline(evaluated: Path):
    rows = _csv(evaluated / "table1.csv")
    assert [r["label"] for r in rows] == [
        "Phase 1 (geometric)", "Phase 2 (object-aware)", "Phase 3 (semantic)", "random", "frontier"]
    for col in ("max_pl", "max_pl_ci95", "tdo_total", "tcs_total", "mc", "tdc", "coverage", "explored_m2",
                "collisions", "vlm_queries", "vlm_query_rate", "vlm_failed", "vlm_cost_usd", "steps_per_s",
                "unique_instances", "unique_classes"):
        assert col in rows[0], col
    assert all(r["scenes"] == "2" and r["episodes"] == "4" for r in rows)
    md = (evaluated / "table1.md").read_text()
    assert "| Policy | Max PL (m) | TDO | TCS |" in md


def test_mc_is_tcs_over_tdo_in_both_tables(evaluated: Path):
    rows = _csv(evaluated / "table1.csv")
    # the baselines move, and every_step counts each new frame they see (a row that only asks or
    # bumps into walls sees none: the tiny agent's may)
    assert all(float(r["tdo_total"]) > 0 for r in rows if r["label"] in ("random", "frontier"))
    for r in rows:
        tdo, tcs, mc = float(r["tdo_total"]), float(r["tcs_total"]), float(r["mc"])
        assert mc == pytest.approx(tcs / tdo, rel=1e-9) if tdo else mc == 0.0
    t2 = json.loads((evaluated / "table2.json").read_text())
    assert [row["scene"] for row in t2["rows"]] == ["boxes-01", "boxes-02"]
    labels = {c["key"].split("|")[0] for c in t2["columns"][1:]}
    assert len(labels) == 5
    for row in t2["rows"]:
        for label in labels:
            tdo, tcs, mc = row[f"{label}|tdo"]["mean"], row[f"{label}|tcs"]["mean"], row[f"{label}|mc"]
            assert mc == pytest.approx(tcs / tdo, rel=1e-9) if tdo else mc == 0.0


def test_path_length_matches_the_pose_trace(evaluated: Path, run_dir: Path):
    records = [json.loads(line) for line in (evaluated / "episodes.jsonl").read_text().splitlines()]
    assert len(records) == 5 * 2 * 2
    for r in records:
        trace = r["trace"]
        assert len(trace) == r["steps"] + 1 == 16
        moves = [math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(trace, trace[1:])]
        # the motion model: a step either stays put (turn, query, blocked) or moves one step
        assert all(m == pytest.approx(0.0, abs=1e-6) or m == pytest.approx(STEP, abs=1e-6) for m in moves)
        assert r["path_length_m"] == pytest.approx(sum(moves), abs=1e-9)
        assert r["path_length_m"] == pytest.approx(path_length(trace))
        assert r["mc"] == (pytest.approx(r["tcs"] / r["tdo"]) if r["tdo"] else 0.0)
    # every row started each (scene, episode) from the same pose
    starts: dict[tuple[str, int], set[tuple[float, ...]]] = {}
    for r in records:
        starts.setdefault((r["scene_id"], r["episode"]), set()).add(tuple(round(v, 9) for v in r["trace"][0]))
    assert all(len(s) == 1 for s in starts.values())
    # and that pose is the env's own reset pose for the protocol's seed
    from semx.env import ExploreEnv
    from semx.spec import load_spec

    env = ExploreEnv(load_spec(run_dir / "spec.yaml"))
    try:
        env.reset(seed=records[0]["seed"], options={"scene_id": records[0]["scene_id"]})
        p = env.last_frame.pose
        assert (p.x, p.y, p.yaw) == pytest.approx(tuple(records[0]["trace"][0]))
    finally:
        env.close()


def test_the_trajectory_figure_is_written(evaluated: Path):
    png = evaluated / "trajectories.png"
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 10_000


def test_records_carry_the_coverage_curve_the_seed_and_the_instances(evaluated: Path, run_dir: Path):
    seed = yaml.safe_load((run_dir / "spec.yaml").read_text())["seed"]
    rows = [json.loads(line) for line in (evaluated / "episodes.jsonl").read_text().splitlines()]
    assert {r["label"] for r in rows} >= {"random", "frontier"}
    for r in rows:
        curve = r["coverage_curve"]
        assert len(curve) == r["steps"] + 1 and all(a <= b + 1e-12 for a, b in zip(curve, curve[1:]))
        assert curve[-1] == pytest.approx(r["coverage"], abs=1e-4)
        assert r["coverage_auc"] == pytest.approx(sum(curve[1:]) / r["steps"])
        assert r["training_seed"] == (seed if r["phase"] is not None else None)
        assert 0 <= r["instance_confidence"] <= r["unique_instances"] + 1e-9
        assert len(r["query_levels"]) == len(r["query_scores"]) == r["vlm_queries"]
        assert 0 <= r["stuck_steps"] <= r["steps"]
    png = evaluated / "coverage.png"
    assert png.is_file() and png.stat().st_size > 10_000


def test_every_drawn_path_point_lies_on_reachable_floor(evaluated: Path, run_dir: Path):
    """The figure draws the pose traces on the top-down map: they must lie inside the room."""
    from semx.env import ExploreEnv
    from semx.spec import load_spec

    records = [json.loads(line) for line in (evaluated / "episodes.jsonl").read_text().splitlines()]
    env = ExploreEnv(load_spec(run_dir / "spec.yaml"))
    try:
        for scene_id in sorted({r["scene_id"] for r in records}):
            env.reset(seed=0, options={"scene_id": scene_id})
            top = env.scene.top_down()
            for r in (r for r in records if r["scene_id"] == scene_id):
                for x, y, _ in r["trace"]:
                    row, col = top.cell_of(x, y)
                    assert 0 <= row < top.reachable.shape[0] and 0 <= col < top.reachable.shape[1]
                    assert top.reachable[row, col], (scene_id, r["label"], x, y)
    finally:
        env.close()


def test_a_later_baseline_joins_the_earlier_rows(evaluated: Path, run_dir: Path):
    res = runner.invoke(app, ["eval", str(run_dir), "--scenes", SCENES, "--episodes", "2", "--steps", "15",
                              "--policy", "random", "--quiet"])
    assert res.exit_code == 0, res.output
    assert len(_csv(evaluated / "table1.csv")) == 5
    # a different protocol starts the tables afresh
    res = runner.invoke(app, ["eval", str(run_dir), "--scenes", "boxes-03", "--episodes", "1", "--steps", "5",
                              "--policy", "random", "--quiet", "--out", str(run_dir / "eval-other")])
    assert res.exit_code == 0, res.output
    assert [r["label"] for r in _csv(run_dir / "eval-other" / "table1.csv")] == ["random"]


def test_unknown_scene_is_one_line_with_close_matches(run_dir: Path):
    res = runner.invoke(app, ["eval", str(run_dir), "--scenes", "boxes-1", "--quiet"])
    assert res.exit_code == 2
    assert "boxes-1" in res.output and "boxes-01" in res.output
    assert "Traceback" not in res.output


def test_run_without_checkpoints_is_refused(run_dir: Path, tmp_path: Path):
    empty = tmp_path / "empty"
    (empty / "checkpoints").mkdir(parents=True)
    (empty / "spec.yaml").write_text((run_dir / "spec.yaml").read_text())
    res = runner.invoke(app, ["eval", str(empty), "--scenes", SCENES])
    assert res.exit_code == 2
    assert "no phase checkpoints" in res.output


def test_checkpoint_that_does_not_fit_is_refused(run_dir: Path):
    res = runner.invoke(app, ["eval", str(run_dir), "--scenes", SCENES, "--set", "env.state_size=8", "--quiet"])
    assert res.exit_code == 2
    assert "observation shape" in res.output
    res = runner.invoke(app, ["eval", str(run_dir), "--scenes", SCENES, "--set", "agent.actor_hidden=[8]", "--quiet"])
    assert res.exit_code == 2
    assert "networks do not fit the spec's agent" in res.output
    # a DDPG run evaluated as a DQN: the checkpoint holds another learner, one line, exit 2
    res = runner.invoke(app, ["eval", str(run_dir), "--scenes", SCENES, "--set", "agent.algo=dqn", "--quiet"])
    assert res.exit_code == 2 and "Traceback" not in res.output
    assert "networks do not fit" in res.output and "holds no DQN" in res.output


def test_baselines_need_no_run(tmp_path: Path, tiny_quickstart):
    spec = tiny_quickstart(tmp_path)
    out = tmp_path / "base"
    res = runner.invoke(app, ["eval", "--spec", str(spec), "--scenes", "boxes-04", "--episodes", "1",
                              "--steps", "10", "--out", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    assert [r["label"] for r in _csv(out / "table1.csv")] == ["random", "frontier"]
    # the spec goes inside the named folder, never beside it (where a user's own spec.yaml may be)
    assert (out / "eval_spec.yaml").is_file() and not (tmp_path / "spec.yaml").exists()
    res = runner.invoke(app, ["eval", "--spec", str(spec), "--policy", "agent"])
    assert res.exit_code == 2 and "needs a RUN" in res.output


def test_quick_summary_evaluates_every_phase_beside_the_baselines(run_dir: Path):
    from semx.evaluation.evaluator import quick_summary

    table = quick_summary(run_dir)
    assert [r["label"] for r in table.rows] == ["Phase 1 (geometric)", "Phase 2 (object-aware)", "Phase 3 (semantic)",
                                                "random", "frontier"]
    assert table.keys()[:4] == ["label", "max_pl", "tdo_total", "tcs_total"]
    assert "unique_instances" in table.keys()


def test_the_summary_pairs_each_phase_with_each_baseline_and_says_its_protocol_is_quick(run_dir: Path, tmp_path: Path):
    import shutil

    from semx.evaluation.evaluator import summary_tables

    run = tmp_path / "run"
    shutil.copytree(run_dir, run, ignore=shutil.ignore_patterns("eval"))
    data = yaml.safe_load((run / "spec.yaml").read_text())
    data["eval"]["episodes"] = 4  # the full protocol: 4 poses; the summary runs 1
    (run / "spec.yaml").write_text(yaml.safe_dump(data))
    summary, paired = summary_tables(run)
    assert summary.title.endswith("quick protocol") and "Quick protocol" in summary.note
    pairs = {(r["label"], r["baseline"]) for r in paired.rows}
    assert pairs == {(f"Phase {k} ({n})", b) for k, n in ((1, "geometric"), (2, "object-aware"), (3, "semantic"))
                     for b in ("random", "frontier")}
    assert len({r["measure"] for r in paired.rows}) == 2 and len(paired.rows) == 12
    assert "start poses" in paired.note


def test_progress_display_and_figure_scene_checks(run_dir: Path, tmp_path: Path):
    out = tmp_path / "fig"
    res = runner.invoke(app, ["eval", str(run_dir), "--scenes", SCENES, "--episodes", "1", "--steps", "5",
                              "--phases", "3", "--policy", "agent,frontier", "--figure-scenes", "boxes-02",
                              "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "Further measures" in res.output and "Per-scene results" in res.output
    assert (out / "trajectories.png").is_file()
    assert [r["label"] for r in _csv(out / "table1.csv")] == ["Phase 3 (semantic)", "frontier"]
    res = runner.invoke(app, ["eval", str(run_dir), "--scenes", SCENES, "--figure-scenes", "boxes-03", "-q"])
    assert res.exit_code == 2 and "not among the evaluated scenes" in res.output
    res = runner.invoke(app, ["eval", str(run_dir), "--scenes", SCENES, "--phases", "4", "-q"])
    assert res.exit_code == 2 and "phase number 1..3" in res.output


def test_eval_reads_the_spec_s_eval_phases_unless_phases_is_given(run_dir: Path, tmp_path: Path):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(run_dir, run, ignore=shutil.ignore_patterns("eval"))
    data = yaml.safe_load((run / "spec.yaml").read_text())
    data["eval"]["phases"] = "last"
    (run / "spec.yaml").write_text(yaml.safe_dump(data))
    common = ["eval", str(run), "--scenes", "boxes-02", "--episodes", "1", "--steps", "5", "--policy", "agent", "-q"]
    res = runner.invoke(app, [*common, "--out", str(tmp_path / "last")])
    assert res.exit_code == 0, res.output
    assert [r["label"] for r in _csv(tmp_path / "last" / "table1.csv")] == ["Phase 3 (semantic)"]
    res = runner.invoke(app, [*common, "--phases", "all", "--out", str(tmp_path / "all")])
    assert res.exit_code == 0, res.output
    assert len(_csv(tmp_path / "all" / "table1.csv")) == 3
    (run / "checkpoints" / "phase-3.pt").unlink()  # a run stopped after phase 2: `last` is its last checkpoint
    res = runner.invoke(app, [*common, "--out", str(tmp_path / "partial")])
    assert res.exit_code == 0, res.output
    assert [r["label"] for r in _csv(tmp_path / "partial" / "table1.csv")] == ["Phase 2 (object-aware)"]


def test_a_run_without_phase_checkpoints_says_so_whatever_eval_phases_says(tmp_path: Path):
    from semx.errors import CheckpointError
    from semx.evaluation.run_evaluation import _phases_to_evaluate

    (tmp_path / "checkpoints").mkdir()
    for spec_phases in ("last", "auto"):
        with pytest.raises(CheckpointError, match="no phase checkpoints"):
            _phases_to_evaluate(tmp_path, None, 3, spec_phases)
