"""docs/results.md is derived from the committed raw records in results/ by scripts/results.py:
re-derive it here, so the document cannot drift from its data."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load():
    spec = importlib.util.spec_from_file_location("semx_results_script", ROOT / "scripts" / "results.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


results = _load()


def _ep(policy, seed, scene, *, phase=0, pl=1.0, tdo=10, tcs=5.0, tdc=0, cov=0.5, inst=3, q=0.0):
    return {"policy": policy, "phase": phase, "train_seed": seed, "scene_id": scene, "episode": 0, "steps": 100,
            "path_length_m": pl, "tdo": tdo, "tcs": tcs, "tdc": tdc, "detector_frames": 100,
            "unique_instances": inst, "unique_classes": inst, "coverage": cov, "collisions": 1, "vlm_queries": 0,
            "vlm_query_rate": q, "a_left": 25, "a_forward": 50, "a_right": 25, "a_query": 0}


def test_estimate_is_the_student_t_interval():
    e = results.estimate([1.0, 2.0, 3.0])
    assert e["mean"] == pytest.approx(2.0)
    assert e["ci95"] == pytest.approx(4.303 * 1.0 / math.sqrt(3))
    assert results.estimate([4.0])["ci95"] is None
    assert results.estimate([])["mean"] is None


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
    assert p1["max_pl"]["mean"] == pytest.approx(3.0)
    assert p1["max_pl"]["ci95"] == pytest.approx(12.706 * math.sqrt((1.5 - 3) ** 2 + (4.5 - 3) ** 2) / math.sqrt(2))
    assert p1["tdo"]["mean"] == pytest.approx(40.0)  # the sum over scenes, as the paper adds up
    assert p1["coverage"]["mean"] == pytest.approx(100 * (0.3 + 0.9) / 2)
    rnd = t1["random"]
    assert rnd["max_pl"]["mean"] == pytest.approx(2.0) and rnd["max_pl"]["n"] == 2  # over scenes
    assert rnd["tdo"] == {"mean": 12.0, "ci95": None, "n": 1}


def test_table2_takes_the_chosen_scenes_only():
    rows = [_ep("Phase 1", 0, "kitchen-23", phase=1, pl=2.0), _ep("Phase 1", 0, "kitchen-24", phase=1, pl=9.0),
            _ep("Phase 1", 1, "kitchen-23", phase=1, pl=4.0)]
    t2 = results.table2(rows, scenes=("kitchen-23",))
    assert list(t2) == ["kitchen-23"]
    assert t2["kitchen-23"]["Phase 1"]["pl"]["mean"] == pytest.approx(3.0)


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
        for key in ("max_pl", "tdo", "tdc"):
            assert ours[row["id"]][key]["mean"] == pytest.approx(row[key]["mean"]), (row["id"], key)
            assert ours[row["id"]][key]["ci95"] == pytest.approx(row[key]["ci95"]), (row["id"], key)


def test_a_missing_input_is_one_line_naming_the_file(tmp_path, capsys):
    assert results.main(["collect-ablation", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"{tmp_path / 'grid.json'}: missing"]
