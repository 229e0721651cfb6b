"""scripts/remeasure.py: two measurements of the same episodes, refused when a path changed."""

from __future__ import annotations

import json
from pathlib import Path

from tests.helpers.scripts import load_script


def _write(path: Path, rows: list[dict]) -> Path:
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


def _row(scene: str, episode: int, tdo: int, path_m: float = 1.0) -> dict:
    return {"label": "random", "scene_id": scene, "episode": episode, "tdo": tdo, "tcs": tdo / 2,
            "unique_instances": 3, "instance_confidence": 2.0, "path_length_m": path_m, "coverage": 0.5,
            "collisions": 1, "actions": [1, 1, 1, 1], "steps": 4}


def test_it_prints_each_label_s_totals_and_refuses_episodes_that_moved(tmp_path, capsys):
    remeasure = load_script("scripts/remeasure.py")
    before = _write(tmp_path / "b.jsonl", [_row("a", 0, 10), _row("a", 1, 20), _row("b", 0, 6)])
    after = _write(tmp_path / "a.jsonl", [_row("a", 0, 8), _row("a", 1, 12), _row("b", 0, 6)])
    assert remeasure.main([str(before), str(after)]) == 0
    out = capsys.readouterr().out
    assert "| random | 3 | 21 | 16 |" in out  # scene a's mean 15 (then 10) plus scene b's 6
    moved = _write(tmp_path / "m.jsonl", [_row("a", 0, 8, path_m=2.0)])
    assert remeasure.main([str(before), str(moved)]) == 1
    assert "took another path" in capsys.readouterr().err
    extra = _write(tmp_path / "x.jsonl", [_row("c", 0, 1)])
    assert remeasure.main([str(before), str(extra)]) == 1


def test_the_seeds_of_one_file_are_kept_apart_and_their_totals_averaged(tmp_path, capsys):
    remeasure = load_script("scripts/remeasure.py")
    rows = [{**_row("a", 0, tdo), "training_seed": seed} for seed, tdo in ((0, 10), (1, 30))]
    before = _write(tmp_path / "b.jsonl", rows)
    after = _write(tmp_path / "a.jsonl", [{**r, "tdo": r["tdo"] // 2} for r in rows])
    assert remeasure.main([str(before), str(after)]) == 0
    assert "| random | 2 | 20 | 10 |" in capsys.readouterr().out


def test_a_results_csv_is_read_as_its_records(tmp_path, capsys):
    """An episodes.csv of results/ (policy, train_seed −1 for a baseline, a_* action counts) reads
    as the same records as the JSONL: a CSV before, a JSONL after."""
    remeasure = load_script("scripts/remeasure.py")
    results = load_script("scripts/results.py", "results_for_remeasure")
    csv_rows = [{"policy": "random", "phase": 0, "train_seed": -1, "scene_id": "a", "episode": e, "steps": 4,
                 "path_length_m": 1.0, "tdo": tdo, "tcs": tdo / 2, "unique_instances": 3, "instance_confidence": 2.0,
                 "coverage": 0.5, "collisions": 1, "a_left": 1, "a_forward": 1, "a_right": 1, "a_query": 1}
                for e, tdo in ((0, 10), (1, 20))]
    before = tmp_path / "episodes.csv"
    results.write_csv(before, results.EPISODE_FIELDS, csv_rows)
    after = _write(tmp_path / "a.jsonl", [{**_row("a", 0, 8), "training_seed": None}, _row("a", 1, 12)])
    assert remeasure.main([str(before), str(after)]) == 0
    assert "| random | 2 | 15 | 10 |" in capsys.readouterr().out
    turned = _write(tmp_path / "t.jsonl", [{**_row("a", 0, 8), "actions": [2, 1, 0, 1]}])
    assert remeasure.main([str(before), str(turned)]) == 1  # the CSV's action counts are compared too
