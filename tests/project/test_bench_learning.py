"""benchmarks/learning.py's aggregation and targets, on hand-made episode records."""

from __future__ import annotations

import pytest

from tests.helpers.scripts import ROOT, load_script


@pytest.fixture(scope="module")
def bench():
    return load_script("benchmarks/learning.py", "bench_learning")


def rec(scene, *, pl=1.0, cov=0.5, inst=10, coll=2, q=0.0, actions=(25, 25, 25, 25), phase=None, tdo=100):
    return {"scene_id": scene, "path_length_m": pl, "coverage": cov, "unique_instances": inst,
            "unique_classes": inst - 1, "tdo": tdo, "tcs": tdo / 2, "collisions": coll,
            "vlm_query_rate": q, "actions": list(actions), "phase": phase, "label": "x"}


def test_phases_average_over_seeds_and_max_pl_is_per_scene(bench):
    by = {
        "Phase 1": {0: [rec("a", pl=2.0), rec("a", pl=4.0), rec("b", pl=1.0)],  # Max PL: (4 + 1) / 2
                    1: [rec("a", pl=1.0), rec("b", pl=1.0)]},
        "random": {-1: [rec("a", cov=0.4), rec("b", cov=0.6)]},
    }
    s = bench.summarise(by)
    assert s["Phase 1"]["max_pl"]["mean"] == pytest.approx((2.5 + 1.0) / 2)
    assert s["Phase 1"]["max_pl"]["n"] == 2  # one value per seed
    assert s["Phase 1"]["tdo"]["mean"] == pytest.approx(200.0)  # Table 1: summed over scenes
    assert s["random"]["coverage"]["mean"] == pytest.approx(0.5) and s["random"]["coverage"]["n"] == 2
    assert s["random"]["actions"] == pytest.approx([0.25] * 4)


def _summary(p1_cov, p1_pl, p1_coll, p3_inst, p3_q, r_cov=0.5, r_pl=3.0, r_coll=10.0, r_inst=10.0):
    m = lambda v: {"mean": v, "ci95": 0.0, "n": 3}  # noqa: E731
    row = lambda cov, pl, coll, inst, q: {"coverage": m(cov), "max_pl": m(pl), "collisions": m(coll),  # noqa: E731
                                          "unique_instances": m(inst), "vlm_query_rate": m(q)}
    return {"Phase 1": row(p1_cov, p1_pl, p1_coll, 10.0, 0.0), "Phase 2": row(0.5, 1.0, 1.0, 10.0, 0.0),
            "Phase 3": row(0.6, 3.0, 1.0, p3_inst, p3_q), "random": row(r_cov, r_pl, r_coll, r_inst, 0.25),
            "frontier": row(0.7, 5.0, 0.5, 13.0, 0.0)}


def test_quickstart_targets_pass_and_fail_where_they_should(bench):
    good = bench.targets(_summary(0.61, 3.5, 5.0, 13.0, 0.10), "quickstart")
    assert len(good) == 10 and all(ok for _, ok, _ in good)
    bad = dict((n, ok) for n, ok, _ in bench.targets(_summary(0.59, 2.0, 10.0, 11.4, 0.40), "quickstart"))
    assert not bad["Phase 1 coverage ≥ random + 10 points"]
    assert not bad["Phase 1 Max PL ≥ random's"]
    assert not bad["Phase 1 collisions/ep < random's"]  # as many as random is not fewer
    assert not bad["Phase 3 unique instances ≥ 1.15 × random's"]
    assert not bad["Phase 3 unique instances ≥ the repaired frontier's"]
    assert not bad["Phase 3 queries on 2–30 % of steps"]
    assert bad["Phase 3 unique instances ≥ Phase 1's"] and bad["Phase 3 coverage ≥ random + 10 points"]
    low = dict((n, ok) for n, ok, _ in bench.targets(_summary(0.61, 3.5, 5.0, 13.0, 0.10, r_cov=0.505), "quickstart"))
    assert not low["Phase 3 coverage ≥ random + 10 points"] and low["Phase 1 coverage ≥ random + 10 points"]
    no_frontier = {k: v for k, v in _summary(0.61, 3.5, 5.0, 13.0, 0.10).items() if k != "frontier"}
    assert "Phase 3 unique instances ≥ the repaired frontier's" not in dict(
        (n, ok) for n, ok, _ in bench.targets(no_frontier, "quickstart"))


def test_explore_targets_compare_phase3_with_frontier(bench):
    res = dict((n, ok) for n, ok, _ in bench.targets(_summary(0.6, 3.5, 5.0, 13.0, 0.1), "explore-cpu"))
    assert res == {"Phase 3 coverage within 5 points of frontier": False, "Phase 3 unique instances ≥ frontier's": True}


def _paired_by(bench, p3_cov, p3_inst, seeds=(0, 1, 2), paths=(1.0, 2.0)):
    """Phase 3 on 2 rooms × 2 poses per seed beside frontier, nbv and the privileged tour."""
    by = {"Phase 3": {}, "frontier": {-1: []}, "nbv": {-1: []}, "privileged-tour": {-1: []}}
    for s in seeds:
        rows = []
        for i, scene in enumerate(("a", "b")):
            for ep in range(2):
                rows.append({**rec(scene, cov=p3_cov + 0.01 * s, inst=p3_inst + s % 2, coll=1, q=0.1, phase=3,
                                   pl=paths[ep]), "episode": ep, "detector_frames": 100})
        by["Phase 3"][s] = rows
    for label, cov, inst in (("frontier", 0.60, 10), ("nbv", 0.70, 12), ("privileged-tour", 0.99, 10.5)):
        by[label][-1] = [{**rec(scene, cov=cov, inst=inst, coll=1), "episode": ep, "detector_frames": 100} for scene in ("a", "b") for ep in range(2)]
    return by


def _line(lines, prefix):
    """The one target line whose name starts with ``prefix``: ``(passed, measured)``."""
    (found,) = [(ok, m) for n, ok, m in lines if n.startswith(prefix)]
    return found


def test_planner_targets_are_paired_and_the_instance_goal_shrinks_to_the_privileged_room(bench):
    by = _paired_by(bench, p3_cov=0.66, p3_inst=11)
    lines = bench.targets(bench.summarise(by), "planners", bench.compare_all(by))
    ok, measured = _line(lines, "Phase 3 − frontier coverage ≥ +5.00 points, interval over seeds above 0")
    assert ok and measured.startswith("+7.00 points [")  # 66, 67, 68 % against 60 %
    # the privileged tour finds 10.5 instances, 0.5 above frontier (under +10 %): the goal is half that room
    ok, measured = _line(lines, "Phase 3 − frontier unique instances ≥ +0.25 (half the privileged tour's room of +0.50)")
    assert ok is False and measured.startswith("+1.33 [")  # 11, 12, 11 against 10; the interval crosses 0
    assert _line(lines, "Phase 3 − nbv coverage: interval over seeds above 0")[0] is False
    assert _line(lines, "Phase 3 loops")[0] is True and _line(lines, "Phase 3 queries on 2–30 % of steps")[0] is True
    loops = bench.targets(bench.summarise(_paired_by(bench, 0.66, 11, paths=(0.2, 2.0))), "planners", [])
    assert _line(loops, "Phase 3 loops")[0] is False  # half the episodes stay under 0.5 m


def test_the_phase_picked_on_val_is_the_one_judged_and_the_query_line_stays_the_last_phase(bench):
    by = _paired_by(bench, p3_cov=0.62, p3_inst=11)
    by["Phase 1"] = {s: [{**r, "coverage": r["coverage"] + 0.06, "vlm_query_rate": 0.0, "phase": 1}
                         for r in rows] for s, rows in by["Phase 3"].items()}
    summary, comps = bench.summarise(by), bench.compare_all(by)
    last = bench.targets(summary, "planners", comps)
    ok, measured = _line(last, "Phase 3 − frontier coverage")
    assert ok is False and measured.startswith("+3.00 points [")  # 62, 63, 64 % against 60 %
    picked = bench.targets(summary, "planners", comps, phase=1)
    ok, measured = _line(picked, "Phase 1 − frontier coverage")
    assert ok and measured.startswith("+9.00 points [")
    assert not [n for n, _, _ in picked if n.startswith("Phase 3 −")]
    assert _line(picked, "Phase 1 collisions/episode")[0] is True and _line(picked, "Phase 1 loops")[0] is True
    assert _line(picked, "Phase 3 queries on 2–30 % of steps")[0] is True  # the phase that queries
    with pytest.raises(SystemExit, match="--phase 2: the records hold Phase 1, Phase 3"):
        bench.targets(summary, "planners", comps, phase=2)


def test_records_mode_reads_committed_csv_and_jsonl(bench, tmp_path):
    by = bench.read_committed([ROOT / "results" / "explore-cpu" / "episodes.csv",
                               ROOT / "results" / "baselines" / "test-4ep" / "episodes.jsonl"])
    assert {"Phase 1", "Phase 2", "Phase 3", "random", "frontier", "nbv", "privileged-tour"} <= set(by)
    assert set(by["frontier"]) == {-1} and len(by["frontier"][-1]) == 128  # from the CSV, the first file
    assert -1 not in by["Phase 3"] and all(len(rows) == 128 for rows in by["Phase 3"].values())
    with pytest.raises(SystemExit, match="nothing.csv: no such records file"):
        bench.read_committed([tmp_path / "nothing.csv"])


def test_the_query_timing_target_compares_the_agent_with_the_new_cell_rule_over_seeds(bench, tmp_path):
    import json

    def row(seed, agent, rule):
        return {"label": "Phase 3 (semantic)", "training_seed": seed,
                "mean_level": {"agent": agent, "random": 0.0, "new-cell": rule, "hindsight": 1.0, "bound": 1.0}}

    path = tmp_path / "asked.jsonl"
    path.write_text("\n".join(json.dumps(r) for r in [row(0, 0.6, 0.4), row(0, 0.4, 0.4), row(1, 0.5, 0.5)]))
    name, ok, measured = bench.query_timing_target(path)
    # per-seed means of agent − rule: +0.1 and 0.0, so +0.05 over the two seeds
    assert ok and "new-cell rule" in name and "agent minus rule +0.050" in measured and "2 training seeds" in measured
    path.write_text("\n".join(json.dumps(r) for r in [row(0, 0.2, 0.4), row(1, 0.3, 0.5)]))
    assert bench.query_timing_target(path)[1] is False
    with pytest.raises(SystemExit, match="no such file"):
        bench.query_timing_target(tmp_path / "missing.jsonl")


def test_paper_cpu_targets_judge_the_greedy_and_the_sampled_phase_1_each_on_its_own(bench):
    s = _summary(0.30, 0.5, 5.0, 13.0, 0.10)  # greedy Phase 1: below random (3.0 m, 50 %)
    s["Phase 1 (sampled)"] = {**s["Phase 1"], "max_pl": {"mean": 4.0, "ci95": 0.0, "n": 3}}
    res = dict((n, ok) for n, ok, _ in bench.targets(s, "paper-cpu"))
    assert res == {"Phase 1 Max PL ≥ random's": False, "Phase 1 (sampled) Max PL ≥ random's": True}
    greedy_only = {k: v for k, v in s.items() if k != "Phase 1 (sampled)"}
    assert [n for n, _, _ in bench.targets(greedy_only, "paper-cpu")] == ["Phase 1 Max PL ≥ random's"]


def _reference(by, label, shift, seeds=(0, 1, 2)):
    """A reference learner's rows: Phase 3's episodes with coverage moved by ``shift`` (record
    units) and one seed's instances one fewer, at the same training seeds and start poses."""
    return {s: [{**r, "coverage": r["coverage"] - shift[s], "unique_instances": r["unique_instances"] - (s == 1),
                 "label": label} for r in by["Phase 3"][s]] for s in seeds}


def test_a_reference_learner_is_judged_by_the_lower_bound_of_the_paired_difference(bench):
    by = _paired_by(bench, p3_cov=0.66, p3_inst=11)
    by["close"] = _reference(by, "close", {0: 0.00, 1: 0.01, 2: 0.02})  # Phase 3 − close: 0, +1, +2 points
    by["ahead"] = _reference(by, "ahead", {0: -0.04, 1: -0.02, 2: -0.03})  # −4, −2, −3 points
    summary, comps = bench.summarise(by), bench.compare_all(by)
    lines = bench.targets(summary, "planners", comps, references=["close", "ahead"])
    ok, measured = _line(lines, "Phase 3 − close coverage: lower 95 % bound over seeds ≥ -2.00 points")
    assert ok and measured.startswith("+1.00 points [-1.48, +3.48]")  # t(2) interval of 0, 1, 2
    ok, measured = _line(lines, "Phase 3 − ahead coverage: lower 95 % bound over seeds ≥ -2.00 points")
    assert ok is False and measured.startswith("-3.00 points [")
    ok, measured = _line(lines, "Phase 3 − close unique instances: lower 95 % bound over seeds ≥ -0.30")
    assert ok is False and measured.startswith("+0.33 [-1.10, +1.77]")  # 0, 1, 0: the interval reaches below
    # sampling is compared with sampling only: a greedy phase has no sampled reference to meet
    with pytest.raises(SystemExit, match=r"none of its rows \(close \(sampled\)\) acts as Phase 3 does \(greedy\)"):
        bench.targets(summary, "planners", comps, references=["close (sampled)"])
    by["elsewhere"] = {s + 10: rows for s, rows in _reference(by, "elsewhere", {0: 0, 1: 0, 2: 0}).items()}
    with pytest.raises(SystemExit, match="elsewhere and Phase 3 share no training seed and start pose"):
        bench.targets(bench.summarise(by), "planners", bench.compare_all(by), references=["elsewhere"])


def test_references_read_a_configurations_trained_rows_under_its_folder_name(bench, tmp_path):
    refs = bench.read_references([ROOT / "results" / "explore-ppo" / "episodes.csv"])
    assert set(refs) == {f"explore-ppo Phase {k} (sampled)" for k in (1, 2, 3)}  # its baseline rows dropped
    assert sorted(refs["explore-ppo Phase 3 (sampled)"]) == list(range(10))
    only_baselines = tmp_path / "baselines" / "episodes.csv"
    only_baselines.parent.mkdir()
    src = (ROOT / "results" / "explore-ppo" / "episodes.csv").read_text(encoding="utf-8").splitlines()
    only_baselines.write_text("\n".join([src[0], *(r for r in src[1:] if r.startswith("random,"))]) + "\n", encoding="utf-8")
    with pytest.raises(SystemExit, match="baselines/episodes.csv: no trained policy's records"):
        bench.read_references([only_baselines])


def test_a_reference_with_phases_is_judged_at_the_judged_phase_only(bench):
    by = _paired_by(bench, p3_cov=0.66, p3_inst=11)
    by["cfg Phase 1"] = _reference(by, "cfg Phase 1", {0: 0.0, 1: 0.0, 2: 0.0})
    by["cfg Phase 3"] = _reference(by, "cfg Phase 3", {0: 0.01, 1: 0.02, 2: 0.03})
    lines = bench.targets(bench.summarise(by), "planners", bench.compare_all(by), references=["cfg Phase 1", "cfg Phase 3"])
    assert [n for n, _, _ in lines if "cfg" in n] == [
        "Phase 3 − cfg Phase 3 coverage: lower 95 % bound over seeds ≥ -2.00 points",
        "Phase 3 − cfg Phase 3 unique instances: lower 95 % bound over seeds ≥ -0.30"]
