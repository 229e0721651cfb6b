"""``eval.phases``: a grid trial evaluates its last phase unless the grid asks for every phase, and its
Table-3 summary reads the last phase's greedy records whatever else was evaluated."""

from __future__ import annotations

import json
from collections import Counter

import pytest

from semx.ablation import run_ablation
from semx.ablation.trial import summarize, table_records
from semx.evaluation.metrics import EpisodeRecord
from tests.ablation.test_ablation import write_grid

EVAL = {"scenes": "test", "episodes": 1, "max_steps": 10}


def _labels(out, key) -> Counter:
    rows = [json.loads(line) for line in (out / "runs" / key / "eval" / "episodes.jsonl").read_text().splitlines()]
    return Counter(r["label"] for r in rows)


@pytest.fixture(scope="module")
def grids(tmp_path_factory):
    folder = tmp_path_factory.mktemp("phases")
    last = write_grid(folder / "last", {"base": "base.yaml", "seeds": 1, "eval": EVAL})
    every = write_grid(folder / "all", {"base": "base.yaml", "seeds": 1,
                                        "eval": {**EVAL, "phases": "all", "acting": "both"}})
    return (run_ablation(last, executor="local", workers=1, output_dir=folder / "last-out"), folder / "last-out",
            run_ablation(every, executor="local", workers=1, output_dir=folder / "all-out"), folder / "all-out")


def test_a_trial_evaluates_its_last_phase_unless_the_grid_asks_for_all(grids):
    last, last_out, every, every_out = grids
    (key_last, rec_last), = last.results.items()
    (key_all, rec_all), = every.results.items()
    assert rec_last["status"] == rec_all["status"] == "completed"
    assert _labels(last_out, key_last) == {"Phase 2 (object-aware)": 1}  # the test set: one boxes scene
    assert _labels(every_out, key_all) == {f"Phase {k} ({n}{s})": 1 for k, n in ((1, "geometric"), (2, "object-aware"))
                                           for s in ("", ", sampled")}
    # `phases: all` and `acting: both` add rows; Table 3's summary stays the last phase's greedy one
    assert rec_all["summary"] == rec_last["summary"]


def _rec(phase, sampled, coverage):
    return EpisodeRecord(label=f"Phase {phase}", scene_id="s", episode=0, seed=1, phase=phase, sampled=sampled,
                         coverage=coverage, path_length_m=1.0)


def test_the_summary_never_averages_sampled_rows_with_greedy_ones():
    recs = [_rec(1, False, 0.1), _rec(2, False, 0.4), _rec(2, True, 0.9)]
    assert table_records(recs, 2) == [recs[1]]
    assert summarize(table_records(recs, 2))["coverage"] == pytest.approx(0.4)
    only_sampled = [_rec(2, True, 0.9)]
    assert table_records(only_sampled, 2) == only_sampled  # `acting: sampled`: its rows are the table's
    with pytest.raises(ValueError, match="no records of phase 3"):
        table_records(recs, 3)
