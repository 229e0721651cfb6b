"""scripts/screen.py: a screen read from grid folders and record files, joined across sources."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.helpers.scripts import ROOT, load_script

RECORDS = ROOT / "results" / "screens" / "quickstart-options.jsonl"


@pytest.fixture(scope="module")
def screen():
    return load_script("scripts/screen.py")


def rows(cells=("option=quickstart", "option=n-step-3"), seeds=(0, 1, 2)):
    out = []
    for line in RECORDS.read_text().splitlines():
        r = json.loads(line)
        if r["training_seed"] is None or (r["label"] in cells and r["training_seed"] in seeds):
            out.append(r)
    return out


def write(path: Path, records) -> Path:
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    return path


def test_two_sources_join_into_one_screen_and_a_seed_in_both_is_refused(screen, tmp_path, capsys):
    early = write(tmp_path / "early.jsonl", rows(seeds=(0, 1)))
    late = write(tmp_path / "late.jsonl", [r for r in rows(seeds=(2,)) if r["training_seed"] is not None])
    assert screen.main([str(early), str(late), "--records", str(tmp_path / "all.jsonl")]) == 0
    out = capsys.readouterr().out
    assert "option=quickstart: training seeds [0, 1, 2]" in out and "option=n-step-3: training seeds [0, 1, 2]" in out
    assert "each cell minus random" in out  # the baseline of the first source is kept
    assert "| Max PL (m) |" in out.splitlines()[2]  # the cell table's head, the paper-cpu targets' measure
    assert any(line.startswith("| random | – | ") for line in out.splitlines())  # its row beside the cells
    joined = [json.loads(line) for line in (tmp_path / "all.jsonl").read_text().splitlines()]
    assert len(joined) == len(rows())
    assert screen.main([str(early), str(early)]) == 2
    assert "option=quickstart seed 0 is in" in capsys.readouterr().err


def test_a_grid_keeps_its_sampled_evaluations_apart(screen, tmp_path):
    grid = tmp_path / "grid"
    cells = []
    for label in ("option=quickstart", "option=n-step-3"):
        key = label.split("=")[1]
        cells.append({"label": label, "trials": [{"key": key}]})
        ev = grid / "runs" / key / "eval"
        ev.mkdir(parents=True)
        mine = [r for r in rows(cells=(label,), seeds=(0,)) if r["training_seed"] is not None]
        write(ev / "episodes.jsonl", mine + [{**r, "sampled": True} for r in mine])
    (grid / "grid.json").write_text(json.dumps({"cells": cells}))
    labels = [r.label for r in screen.grid_records(grid)]
    assert list(dict.fromkeys(labels)) == ["option=quickstart", "option=quickstart (sampled)",
                                           "option=n-step-3", "option=n-step-3 (sampled)"]
    assert labels.count("option=quickstart (sampled)") == labels.count("option=quickstart") == 32


def test_a_grid_evaluating_every_phase_is_read_by_its_last(screen, tmp_path):
    grid = tmp_path / "grid"
    ev = grid / "runs" / "k" / "eval"
    ev.mkdir(parents=True)
    mine = [r for r in rows(cells=("option=quickstart",), seeds=(0,)) if r["training_seed"] is not None]
    write(ev / "episodes.jsonl", [{**r, "phase": 1, "coverage": 0.0} for r in mine] + [{**r, "phase": 2} for r in mine])
    (grid / "grid.json").write_text(json.dumps({"cells": [{"label": "option=quickstart", "trials": [{"key": "k"}]}]}))
    got = screen.grid_records(grid)
    assert len(got) == len(mine) and all(r.coverage > 0 for r in got)  # `eval.phases: all`: Phase 1 left out


def test_cells_and_reference_pick_what_is_compared_with_what(screen, tmp_path, capsys):
    both = write(tmp_path / "both.jsonl", rows(cells=("option=quickstart", "option=n-step-3", "option=floor-reward")))
    assert screen.main([str(both), "--cells", "option=n-step-3", "--cells", "option=f*",
                        "--reference", "option=floor-reward"]) == 0
    out = capsys.readouterr().out
    assert "option=quickstart: training seeds" not in out
    assert out.index("option=floor-reward: training seeds") < out.index("option=n-step-3: training seeds")
    assert "| option=n-step-3 | option=floor-reward | Coverage (%) | 3 | 32 |" in out
    assert screen.main([str(both), "--reference", "option=nope"]) == 2
    assert "--reference: no cell 'option=nope' among option=quickstart" in capsys.readouterr().err
    assert screen.main([str(both), "--cells", "*sampled*"]) == 2
    assert "--cells: no cell matches *sampled*" in capsys.readouterr().err


def test_a_configurations_csv_is_a_source_with_a_cell_per_phase(screen, tmp_path, capsys):
    results = load_script("scripts/results.py", "semx_results_script")
    base = {"steps": 100, "path_length_m": 5.0, "tdo": 10, "tcs": 5.0, "tdc": 0, "detector_frames": 100,
            "unique_instances": 10, "unique_classes": 9, "collisions": 1, "vlm_queries": 0, "vlm_query_rate": 0.0,
            "a_left": 25, "a_forward": 50, "a_right": 25, "a_query": 0}
    rows = [{**base, "policy": f"Phase {k} (sampled)", "phase": k, "train_seed": s, "scene_id": room, "episode": 0,
             "coverage": 0.5 + 0.1 * (k == 1) + 0.01 * s + 0.02 * i}
            for k in (1, 3) for s in (0, 1, 2) for i, room in enumerate(("a", "b"))]
    rows.append({**base, "policy": "random", "phase": 0, "train_seed": -1, "scene_id": "a", "episode": 0, "coverage": 0.1})
    path = tmp_path / "val-episodes.csv"
    results.write_csv(path, results.EPISODE_FIELDS, rows)
    assert screen.main([str(path), "--reference", "Phase 3 (sampled)"]) == 0
    out = capsys.readouterr().out
    assert "| Phase 1 (sampled) | Phase 3 (sampled) | Coverage (%) | 3 | 2 | +10.0" in out
    # the baseline row is no cell: no seeds of its own, and never compared as one
    assert "random: training seeds" not in out
    assert any(line.startswith("| random | – | ") for line in out.splitlines())
    assert "| random | Phase 3" not in out
