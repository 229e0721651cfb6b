"""docs/results.md is derived from the committed raw records in results/ by scripts/results.py:
re-derive it here, so the document cannot drift from its data."""

from __future__ import annotations

import json
import math

import pytest

from tests.helpers.scripts import ROOT, load_script


def _load():
    return load_script("scripts/results.py", "semx_results_script")


results = _load()


def _ep(policy, seed, scene, *, phase=0, pl=1.0, tdo=10, tcs=5.0, tdc=0, cov=0.5, inst=3, q=0.0):
    return {"policy": policy, "phase": phase, "train_seed": seed, "scene_id": scene, "episode": 0, "steps": 100,
            "path_length_m": pl, "tdo": tdo, "tcs": tcs, "tdc": tdc, "detector_frames": 100,
            "unique_instances": inst, "unique_classes": inst, "coverage": cov, "collisions": 1, "vlm_queries": 0,
            "vlm_query_rate": q, "a_left": 25, "a_forward": 50, "a_right": 25, "a_query": 0}


def test_the_script_has_no_statistics_of_its_own():
    text = (ROOT / "scripts" / "results.py").read_text(encoding="utf-8")
    for formula in ("_T975", "4.303", "12.706", "1.96", "sqrt"):
        assert formula not in text, formula


def test_phase_rows_average_seed_means_and_baselines_use_their_scenes():
    rows = []
    for seed, scale in ((0, 1.0), (1, 3.0)):
        rows += [_ep("Phase 1", seed, "a", phase=1, pl=1.0 * scale, tdo=10, cov=0.2 * scale),
                 _ep("Phase 1", seed, "b", phase=1, pl=2.0 * scale, tdo=30, cov=0.4 * scale)]
    rows += [_ep("random", -1, "a", pl=1.0, tdo=5), _ep("random", -1, "b", pl=3.0, tdo=7)]
    t1 = results.table1(rows)
    assert list(t1) == ["Phase 1", "random"]
    p1 = t1["Phase 1"]
    # Max PL per seed: mean over scenes of each scene's best, 1.5 and 4.5 -> mean 3.0 over 2 seeds
    assert p1["max_pl"].mean == pytest.approx(3.0)
    assert p1["max_pl"].ci95 == pytest.approx(12.706 * math.sqrt((1.5 - 3) ** 2 + (4.5 - 3) ** 2) / math.sqrt(2),
                                              rel=1e-4)
    assert p1["max_pl"].label == "over 2 training seeds" and p1["over"] == "2 training seeds"
    assert p1["tdo_total"].mean == pytest.approx(40.0)  # the sum over scenes, as the paper adds up
    assert p1["coverage"].mean == pytest.approx(100 * (0.3 + 0.9) / 2)
    rnd = t1["random"]
    assert rnd["max_pl"].mean == pytest.approx(2.0) and rnd["max_pl"].n == 2 and rnd["max_pl"].over == "rooms"
    assert rnd["coverage"].over == "episodes"
    assert rnd["tdo_total"] == 12.0  # one total: no interval
    assert rnd["over"] == "2 episodes; Max PL: 2 rooms"
    md = results.table1_markdown(t1)
    assert md.splitlines()[0].endswith("| ± over |") and "| 2 episodes; Max PL: 2 rooms |" in md


def test_phases_are_paired_with_the_baselines_on_the_same_start_poses():
    rows = [_ep("Phase 1", seed, room, phase=1, cov=cov + 0.1 * seed, inst=inst + seed)
            for seed in (0, 1, 2) for room, cov, inst in (("a", 0.5, 10), ("b", 0.7, 12))]
    rows += [_ep("random", -1, "a", cov=0.4, inst=10), _ep("random", -1, "b", cov=0.5, inst=10)]
    (c,) = results.comparisons(rows)
    d = c.differences["coverage"]
    assert d.per_seed == {0: pytest.approx(0.15), 1: pytest.approx(0.25), 2: pytest.approx(0.35)}
    assert d.over_seeds.n == 3 and d.over_episodes.n == 2
    md = results.paired_markdown([c])
    assert "| Phase 1 − random | Coverage (%) | 3 × 2 | +25.0 ± 24.8 |" in md
    assert "- Phase 1 − random, +5 coverage points: " in md and "- Phase 1 − random, +10 % instances" in md


def test_table2_takes_the_chosen_scenes_only():
    rows = [_ep("Phase 1", 0, "kitchen-23", phase=1, pl=2.0), _ep("Phase 1", 0, "kitchen-24", phase=1, pl=9.0),
            _ep("Phase 1", 1, "kitchen-23", phase=1, pl=4.0)]
    t2 = results.table2(rows, scenes=("kitchen-23",))
    assert list(t2) == ["kitchen-23"]
    assert t2["kitchen-23"]["Phase 1"]["pl"].mean == pytest.approx(3.0)
    assert t2["kitchen-23"]["Phase 1"]["over"] == "2 training seeds"


def test_fill_blocks_replaces_named_blocks_and_reports_missing_ones():
    doc = "intro\n<!-- results:table1:x -->\nold\n<!-- /results -->\n<!-- results:table1:z -->\n<!-- /results -->\n"
    new, missing, empty = results.fill_blocks(doc, {"table1:x": "| new |", "table1:y": "| y |"})
    assert new.startswith("intro\n<!-- results:table1:x -->\n| new |\n<!-- /results -->\n")
    assert missing == ["table1:y"] and empty == ["table1:z"]
    again, _, _ = results.fill_blocks(new, {"table1:x": "| new |"})
    assert again == new


def test_published_tables_are_what_the_committed_records_give(capsys):
    for config in results.CONFIGS:
        assert (ROOT / "results" / config / "episodes.csv").is_file(), f"results/{config}/episodes.csv missing"
    assert (ROOT / "results" / "ablation" / "table3.md").is_file()
    assert results.tables(write=False, check=True) == 0, capsys.readouterr().err


def test_check_fails_when_a_published_number_is_edited(tmp_path, monkeypatch):
    doc = results.DOC.read_text(encoding="utf-8")
    start = doc.index("<!-- results:table1:paper-cpu -->")
    row = doc.index("| Phase 1 |", start)
    cell = doc.index("|", row + 3) + 2  # the first value after "| Phase 1 |"
    edited = doc[:cell] + ("9" if doc[cell] != "9" else "8") + doc[cell + 1:]
    fake = tmp_path / "results.md"
    fake.write_text(edited, encoding="utf-8")
    monkeypatch.setattr(results, "DOC", fake)
    assert results.tables(write=False, check=True) == 1


def test_table3_agrees_with_the_one_semx_ablate_wrote():
    import json

    ours = {r["id"]: r for r in results.derive()[0]["ablation"]["table3"]}
    theirs = json.loads((ROOT / "results" / "ablation" / "table3.json").read_text(encoding="utf-8"))["rows"]
    assert len(theirs) == len(ours) == 5
    for row in theirs:
        for key, mine in (("max_pl", "max_pl"), ("tdo", "tdo_total"), ("tdc", "tdc_total")):
            assert ours[row["id"]][mine]["mean"] == pytest.approx(row[key]["mean"]), (row["id"], key)
            # semx ablate wrote its table with t = 4.303, the three-decimal t_{0.975, 2} = 4.30265
            assert ours[row["id"]][mine]["ci95"] == pytest.approx(row[key]["ci95"], rel=1e-4), (row["id"], key)


def test_a_missing_input_is_one_line_naming_the_file(tmp_path, capsys):
    assert results.main(["collect-ablation", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"{tmp_path / 'grid.json'}: missing"]


def test_collect_reads_the_records_benchmarks_learning_writes(tmp_path):
    import argparse

    learning = load_script("benchmarks/learning.py", "semx_learning_bench")
    p = results.PROTOCOL
    args = argparse.Namespace(scenes=p.scenes, episodes=p.episodes, steps=p.steps, eval_seed=p.seed)
    key = learning._protocol_key(args)
    assert key == p.key() and results.EVAL_PROTOCOL["episodes"] == p.episodes  # the same protocol, one name
    assert results._baseline_records(tmp_path, key).name == f"bench-baselines-{key}.jsonl"  # none yet: named
    (tmp_path / f"bench-baselines-{key}-0badc0de.jsonl").write_text("", encoding="utf-8")
    assert results._baseline_records(tmp_path, key).name == f"bench-baselines-{key}-0badc0de.jsonl"


def _grid_out(path, trials, completed):
    """A `semx ablate` output folder of one cell: ``trials`` (seed, key), of which ``completed``
    have a result and evaluation records."""
    cell = {"id": 1, "choices": {"arm": "a"}, "info": "", "label": "arm=a", "input_shape": 128,
            "reward_type": "geom", "trials": [{"seed": s, "key": k} for s, k in trials]}
    path.mkdir(parents=True)
    (path / "grid.json").write_text(json.dumps({"source": "g.yaml", "cells": [cell]}), encoding="utf-8")
    for seed, key in trials:
        if key not in completed:
            continue
        run = path / "runs" / key
        (run / "eval").mkdir(parents=True)
        (run / "result.json").write_text(json.dumps({"status": "completed", "train_s": 1.0}), encoding="utf-8")
        rec = {**_ep("x", seed, "kitchen-23", cov=0.25 + seed / 10), "label": "final", "actions": [1, 2, 3, 4],
               "query_levels": [1, -1]}
        (run / "eval" / "episodes.jsonl").write_text(json.dumps(rec) + "\n", encoding="utf-8")


def test_collect_grid_keeps_trials_collected_before_whose_folders_are_elsewhere(tmp_path, monkeypatch):
    monkeypatch.setattr(results, "RESULTS", tmp_path / "results")
    _grid_out(tmp_path / "first", [(0, "k0"), (1, "k1")], completed={"k0"})
    results.collect_grid("g", tmp_path / "first")
    first = (tmp_path / "results" / "g" / "episodes.csv").read_text(encoding="utf-8")
    # the same grid for its remaining seed, on another machine: k0's folder is not there
    _grid_out(tmp_path / "second", [(1, "k1")], completed={"k1"})
    out = results.collect_grid("g", tmp_path / "second")
    rows = results.read_csv(out / "episodes.csv")
    assert sorted((r["train_seed"], r["coverage"]) for r in rows) == [(0, 0.25), (1, 0.35)]
    assert all(r["query_levels"] == [1, -1] and r["policy"] == "a" for r in rows)
    trials = json.loads((out / "trials.json").read_text(encoding="utf-8"))
    assert {k: v["status"] for k, v in trials.items()} == {"k0": "completed", "k1": "completed"}
    grid = json.loads((out / "grid.json").read_text(encoding="utf-8"))
    assert [t["key"] for t in grid["cells"][0]["trials"]] == ["k0", "k1"]
    # collecting again changes nothing, and the first collection's row is written as it was
    results.collect_grid("g", tmp_path / "second")
    assert results.read_csv(out / "episodes.csv") == rows
    assert first.splitlines()[1] in (out / "episodes.csv").read_text(encoding="utf-8").splitlines()


def _bench_out(path, seeds, *, baselines=True, evaluated=None):
    """A benchmarks/learning.py output folder: a run folder per seed (``evaluated`` of them with
    their records) and the baselines' records."""
    key = results.PROTOCOL.key()
    for s in seeds:
        run = path / f"seed-{s}"
        run.mkdir(parents=True)
        (run / "spec.yaml").write_text(f"seed: {s}\n", encoding="utf-8")
        (run / "metadata.json").write_text(json.dumps({"seed": s, "status": "completed"}), encoding="utf-8")
        (run / "metrics.jsonl").write_text(json.dumps({"type": "scalars", "step": 100, "phase": 0,
                                                       "charts/steps_per_second": 10.0 + s}) + "\n", encoding="utf-8")
        if evaluated is None or s in evaluated:
            recs = [{**_ep("x", s, "kitchen-23", cov=0.1 * (s + 1)), "phase": k, "label": "x"} for k in (1, 2)]
            (run / f"bench-eval-{key}.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs), encoding="utf-8")
    if baselines:
        rec = {**_ep("random", -1, "kitchen-23"), "phase": None, "label": "random"}
        (path / f"bench-baselines-{key}-abc.jsonl").write_text(json.dumps(rec) + "\n", encoding="utf-8")


def test_collect_adds_seeds_to_an_earlier_collection_of_the_same_protocol(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(results, "RESULTS", tmp_path / "results")
    _bench_out(tmp_path / "first", [0, 1])
    results.collect("explore-cpu", tmp_path / "first", commit="aaa")
    # another machine: seeds 1 (again) and 2 evaluated, 3 still training, no baseline records
    _bench_out(tmp_path / "second", [1, 2, 3], baselines=False, evaluated={1, 2})
    out = results.collect("explore-cpu", tmp_path / "second", commit="bbb")
    assert "left out: seeds [3]" in capsys.readouterr().err
    rows = results.read_csv(out / "episodes.csv")
    assert [(r["policy"], r["train_seed"]) for r in rows] == [
        ("Phase 1", 0), ("Phase 2", 0), ("Phase 1", 1), ("Phase 2", 1), ("Phase 1", 2), ("Phase 2", 2), ("random", -1)]
    info = json.loads((out / "runs.json").read_text(encoding="utf-8"))
    assert {s: v["commit"] for s, v in info["seeds"].items()} == {"0": "aaa", "1": "bbb", "2": "bbb"}
    assert [r["train_seed"] for r in results.read_csv(out / "training.csv")] == [0, 1, 2]
    # another protocol is not merged: an earlier collection of it is replaced
    info["protocol"] = {**info["protocol"], "episodes": 1}
    (out / "runs.json").write_text(json.dumps(info), encoding="utf-8")
    results.collect("explore-cpu", tmp_path / "first", commit="ccc")
    assert {r["train_seed"] for r in results.read_csv(out / "episodes.csv")} == {0, 1, -1}


def _seed_grid(path, seeds, *, completed, episodes=4, scene="kitchen-23"):
    """A one-cell `semx ablate` grid of a configuration's seeds: its trials' folders as a trial
    leaves them (last phase evaluated, sampled), ``completed`` of them finished."""
    cell = {"id": 1, "choices": {}, "info": "", "label": "base", "trials": [{"seed": s, "key": f"k{s}"} for s in seeds]}
    path.mkdir(parents=True)
    (path / "grid.json").write_text(json.dumps({"source": "g.yaml", "cells": [cell]}), encoding="utf-8")
    for s in seeds:
        run = path / "runs" / f"k{s}"
        (run / "eval").mkdir(parents=True)
        (run / "spec.yaml").write_text(f"seed: {s}\n", encoding="utf-8")
        (run / "metadata.json").write_text(json.dumps({"seed": s, "status": "completed"}), encoding="utf-8")
        (run / "metrics.jsonl").write_text(json.dumps({"type": "scalars", "step": 100, "phase": 1,
                                                       "charts/steps_per_second": 5.0}) + "\n", encoding="utf-8")
        if s not in completed:
            continue
        (run / "result.json").write_text(json.dumps({"status": "completed", "train_s": 812.4}), encoding="utf-8")
        plan = {"scenes": [scene], "episodes": episodes, "max_steps": 100, "seed": 1000}
        (run / "eval" / "protocol.json").write_text(json.dumps(plan), encoding="utf-8")
        rec = {**_ep("x", s, scene, cov=0.5 + s / 100), "phase": 2, "sampled": True, "label": "Phase 2 (b, sampled)"}
        (run / "eval" / "episodes.jsonl").write_text(json.dumps(rec) + "\n", encoding="utf-8")


def test_collect_adds_the_seeds_of_a_one_cell_grid_to_a_configuration(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(results, "RESULTS", tmp_path / "results")
    _bench_out(tmp_path / "bench", [0])
    results.collect("explore-cpu", tmp_path / "bench", commit="aaa")
    _seed_grid(tmp_path / "grid", [1, 2, 3], completed={1, 2})
    out = results.collect("explore-cpu", tmp_path / "grid", commit="bbb")
    assert "not completed yet, left out: seeds [3]" in capsys.readouterr().err
    rows = results.read_csv(out / "episodes.csv")
    assert [(r["policy"], r["train_seed"]) for r in rows] == [
        ("Phase 1", 0), ("Phase 2", 0), ("Phase 2 (sampled)", 1), ("Phase 2 (sampled)", 2), ("random", -1)]
    assert [r["coverage"] for r in rows if r["train_seed"] in (1, 2)] == [0.51, 0.52]
    info = json.loads((out / "runs.json").read_text(encoding="utf-8"))
    assert {s: (v["commit"], v.get("train_s")) for s, v in info["seeds"].items()} == {
        "0": ("aaa", None), "1": ("bbb", 812), "2": ("bbb", 812)}
    assert (out / "spec.yaml").read_text(encoding="utf-8") == "seed: 0\n"  # the first seed's spec stays
    assert [r["train_seed"] for r in results.read_csv(out / "training.csv")] == [0, 1, 2]


@pytest.mark.parametrize(("change", "message"), [
    ({"episodes": 2}, r"protocol.json: \{'episodes': 2, 'steps': 100, 'seed': 1000\}, not the protocol's"),
    ({"scene": "bedroom-23"}, "seed 1 was evaluated on 1 scenes, not the baselines' 1 .bedroom-23, kitchen-23 differ"),
])
def test_collect_refuses_a_grid_evaluated_off_the_protocol(tmp_path, monkeypatch, change, message):
    monkeypatch.setattr(results, "RESULTS", tmp_path / "results")
    _bench_out(tmp_path / "bench", [0])
    results.collect("explore-cpu", tmp_path / "bench", commit="aaa")
    before = (tmp_path / "results" / "explore-cpu" / "episodes.csv").read_text(encoding="utf-8")
    _seed_grid(tmp_path / "grid", [1], completed={1}, **change)
    with pytest.raises(SystemExit, match=message):
        results.collect("explore-cpu", tmp_path / "grid", commit="bbb")
    assert (tmp_path / "results" / "explore-cpu" / "episodes.csv").read_text(encoding="utf-8") == before


def test_collect_takes_a_grid_of_one_cell_only(tmp_path, monkeypatch):
    monkeypatch.setattr(results, "RESULTS", tmp_path / "results")
    _grid_out(tmp_path / "two", [(0, "k0")], completed={"k0"})
    grid = json.loads((tmp_path / "two" / "grid.json").read_text(encoding="utf-8"))
    grid["cells"].append({**grid["cells"][0], "id": 2})
    (tmp_path / "two" / "grid.json").write_text(json.dumps(grid), encoding="utf-8")
    with pytest.raises(SystemExit, match="a grid of 2 cells; collect takes one configuration"):
        results.collect("explore-cpu", tmp_path / "two")


def test_two_configurations_last_phases_pair_on_seed_room_and_pose(tmp_path, monkeypatch):
    """``config_comparisons``: each pair's last phases (a sampled row as it was evaluated),
    paired on (training seed, room, pose), the earlier phases and the baselines left out."""
    def rows(policy, phase, cov0):
        return [_ep(policy, seed, room, phase=phase, cov=cov0 + 0.1 * seed + 0.05 * i)
                for seed in (0, 1) for i, room in enumerate(("a", "b"))]

    a = rows("Phase 1", 1, 0.9) + rows("Phase 3 (sampled)", 3, 0.6) + [_ep("random", -1, "a", cov=0.0)]
    b = rows("Phase 3", 3, 0.4) + [_ep("random", -1, "a", cov=0.0)]
    for name, data in (("new", a), ("old", b)):
        results.write_csv(tmp_path / name / "episodes.csv", results.EPISODE_FIELDS, data)
    monkeypatch.setattr(results, "RESULTS", tmp_path)
    monkeypatch.setattr(results, "CONFIG_PAIRS", (("new", "old"),))
    (c,) = results.config_comparisons()
    assert (c.label, c.baseline) == ("new Phase 3 (sampled)", "old Phase 3")
    d = c.differences["coverage"]
    assert d.per_seed == {0: pytest.approx(0.2), 1: pytest.approx(0.2)} and d.pairs == 4
    assert "| new Phase 3 (sampled) − old Phase 3 | Coverage (%) | 2 × 2 | +20.0" in results.paired_markdown(
        [c], what="configuration − configuration")


def test_collect_grid_reads_a_trial_by_its_last_phase_and_keeps_sampled_rows_apart(tmp_path, monkeypatch):
    monkeypatch.setattr(results, "RESULTS", tmp_path / "results")
    _grid_out(tmp_path / "grid", [(0, "k0")], completed={"k0"})
    ev = tmp_path / "grid" / "runs" / "k0" / "eval" / "episodes.jsonl"
    base = json.loads(ev.read_text(encoding="utf-8"))
    recs = [{**base, "phase": 1, "coverage": 0.9}, {**base, "phase": 2}, {**base, "phase": 2, "sampled": True}]
    ev.write_text("".join(json.dumps(r) + "\n" for r in recs), encoding="utf-8")
    rows = results.read_csv(results.collect_grid("g", tmp_path / "grid") / "episodes.csv")
    assert sorted(r["policy"] for r in rows) == ["a", "a (sampled)"]  # Phase 1's row left out (eval.phases: all)
    assert all(r["coverage"] == 0.25 for r in rows)


def test_a_pair_may_name_one_cell_of_a_grids_records(tmp_path, monkeypatch):
    """``config/cell`` in :data:`CONFIG_PAIRS`: that cell's rows only (collect-grid names a row by
    its cell), labelled by its phase; a cell the records lack is one clear line."""
    def rows(policy, cov0, phase=3, cell=1):
        return [{**_ep(policy, seed, room, phase=phase, cov=cov0 + 0.1 * seed), "cell": cell}
                for seed in (0, 1) for room in ("a", "b")]

    new = [{k: v for k, v in r.items() if k != "cell"} for r in rows("Phase 3 (sampled)", 0.8)]
    grid = rows("ppo (sampled)", 0.5) + rows("ppo-15k (sampled)", 0.7, cell=2)
    results.write_csv(tmp_path / "new" / "episodes.csv", results.EPISODE_FIELDS, new)
    results.write_csv(tmp_path / "ref" / "episodes.csv", ("cell", *results.EPISODE_FIELDS), grid)
    monkeypatch.setattr(results, "RESULTS", tmp_path)
    monkeypatch.setattr(results, "CONFIG_PAIRS", (("new", "ref/ppo"), ("new", "ref/ppo-15k")))
    short, long = results.config_comparisons()
    assert (short.label, short.baseline, long.baseline) == ("new Phase 3 (sampled)", "ref/ppo Phase 3 (sampled)",
                                                            "ref/ppo-15k Phase 3 (sampled)")
    assert short.differences["coverage"].mean == pytest.approx(0.3) and long.differences["coverage"].mean == pytest.approx(0.1)
    monkeypatch.setattr(results, "CONFIG_PAIRS", (("new", "ref/dqn"),))
    with pytest.raises(SystemExit, match="ref/dqn: no rows of cell 'dqn' in its records"):
        results.config_comparisons()
