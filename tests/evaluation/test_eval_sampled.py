"""``eval.acting``: the agent's phases evaluated greedily, sampled with its own exploration noise,
or both, each in rows of their own; sampled episodes are the same every time and on workers."""

from __future__ import annotations

import dataclasses

import pytest
from typer.testing import CliRunner

from semx.cli import app
from semx.evaluation.evaluator import evaluate
from semx.evaluation.metrics import EpisodeRecord
from semx.spec import load_spec

runner = CliRunner()
SCENES = ["boxes-01", "boxes-02"]
TIMING = {"wall_s", "steps_per_s"}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, tiny_quickstart):
    tmp = tmp_path_factory.mktemp("sampled")
    spec = tiny_quickstart(tmp)
    res = runner.invoke(app, ["train", str(spec), "--name", "tiny", "--output-dir", str(tmp / "runs"), "-q"])
    assert res.exit_code == 0, res.output
    return tmp / "runs" / "tiny"


def _records(run_dir, acting, workers=0, sigma=None):
    overrides = [f"eval.acting={acting}"] + ([f"agent.noise.sigma_final={sigma}"] if sigma is not None else [])
    spec = load_spec(run_dir / "spec.yaml", overrides=overrides)
    return evaluate(spec, run_dir=run_dir, phases=[1, 3], baselines=["random"], scenes=SCENES, episodes=2,
                    steps=15, workers=workers).records


def _fields(rec):
    return {f.name: getattr(rec, f.name) for f in dataclasses.fields(EpisodeRecord) if f.name not in TIMING}


def test_both_gives_the_greedy_rows_unchanged_and_sampled_rows_of_their_own(run_dir):
    greedy = _records(run_dir, "greedy")
    both = _records(run_dir, "both", sigma=0.5)
    labels = list(dict.fromkeys(r.label for r in both))
    assert labels == ["Phase 1 (geometric)", "Phase 1 (geometric, sampled)", "Phase 3 (semantic)",
                      "Phase 3 (semantic, sampled)", "random"]
    plain = [r for r in both if not r.sampled]
    assert [_fields(r) for r in plain] == [_fields(r) for r in greedy]
    sampled = [r for r in both if r.sampled]
    assert {r.label for r in sampled} == {"Phase 1 (geometric, sampled)", "Phase 3 (semantic, sampled)"}
    assert all(r.phase in (1, 3) for r in sampled) and not any(r.sampled for r in greedy)
    # the same start poses, other actions: the noise changes what the agent does
    pairs = list(zip([r for r in plain if r.phase], sampled))
    assert all(a.seed == b.seed and a.trace[0] == b.trace[0] for a, b in pairs)
    assert any(a.actions != b.actions for a, b in pairs)


def test_sampled_episodes_repeat_and_are_the_same_on_workers(run_dir):
    first = _records(run_dir, "sampled", sigma=0.5)
    again = _records(run_dir, "sampled", sigma=0.5)
    workers = _records(run_dir, "sampled", workers=2, sigma=0.5)
    assert [_fields(r) for r in first] == [_fields(r) for r in again] == [_fields(r) for r in workers]
    assert [r.label for r in first if r.phase] == ["Phase 1 (geometric, sampled)"] * 4 + ["Phase 3 (semantic, sampled)"] * 4


def test_a_zero_noise_samples_the_greedy_episode(run_dir):
    greedy = {(_fields(r)["scene_id"], r.episode, r.phase): r.actions for r in _records(run_dir, "greedy") if r.phase}
    zero = {(r.scene_id, r.episode, r.phase): r.actions for r in _records(run_dir, "sampled", sigma=0.0) if r.phase}
    assert zero == greedy


def test_a_bad_acting_value_is_one_line_naming_the_field(run_dir, tmp_path):
    res = runner.invoke(app, ["eval", str(run_dir), "--set", "eval.acting=noisy", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert "eval.acting" in res.output and "Traceback" not in res.output


def _acting_script():
    from tests.helpers.scripts import load_script

    return load_script("scripts/acting.py")


def test_the_acting_script_pairs_sampled_with_greedy(run_dir, tmp_path, capsys):
    from semx.evaluation.tables import read_records, write_records

    both, greedy = tmp_path / "both.jsonl", tmp_path / "greedy.jsonl"
    write_records(both, _records(run_dir, "both", sigma=0.5))
    write_records(greedy, _records(run_dir, "greedy"))
    script = _acting_script()
    assert script.main([str(both), "--records", str(tmp_path / "kept.jsonl")]) == 0
    out = capsys.readouterr().out
    assert "| Phase 3 (semantic, sampled) | Phase 3 (semantic) | Coverage (%) |" in out
    assert "| Phase 1 (geometric, sampled) | Phase 1 (geometric) |" in out
    assert len(read_records(tmp_path / "kept.jsonl")) == len(read_records(both))
    assert script.main([str(greedy)]) == 2
    assert "eval.acting=both" in capsys.readouterr().err


def test_the_screen_script_pairs_each_cell_with_the_first(tmp_path, capsys):
    import json

    from semx.evaluation.tables import write_records
    from tests.helpers.scripts import load_script

    screen = load_script("scripts/screen.py")
    cells = []
    for cid, label, cov in ((1, "mask_query=false", 0.5), (2, "mask_query=true", 0.6)):
        trials = []
        for seed in (0, 1):
            key = f"k{cid}{seed}"
            recs = [EpisodeRecord(label="Phase 3 (semantic)", scene_id=f"room-{i}", episode=0, seed=i, steps=10,
                                  path_length_m=1.0, tdo=1, tcs=0.5, tdc=0, coverage=cov + 0.01 * (i + seed),
                                  unique_instances=3 + cid, phase=3, training_seed=seed) for i in range(3)]
            (tmp_path / "runs" / key / "eval").mkdir(parents=True)
            write_records(tmp_path / "runs" / key / "eval" / "episodes.jsonl", recs)
            trials.append({"seed": seed, "key": key})
        cells.append({"id": cid, "label": label, "choices": {}, "trials": trials})
    (tmp_path / "grid.json").write_text(json.dumps({"cells": cells}), encoding="utf-8")
    assert screen.main([str(tmp_path), "--records", str(tmp_path / "kept.jsonl")]) == 0
    out = capsys.readouterr().out
    assert "| mask_query=true | mask_query=false | Coverage (%) | 2 | 3 | +10.0 ± 0.0 |" in out
    # each cell over its seeds: coverage 61 and 62 % for mask_query=true (0.6 + 0.01 (i + seed), i = 0..2)
    assert "| mask_query=true | 2 | 61.5 ± 6.4 | 5.00 ± 0.00 |" in out
    assert screen.main([str(tmp_path / "kept.jsonl")]) == 0 and "+10.0" in capsys.readouterr().out
    assert screen.main([str(tmp_path / "nothing")]) == 2
    # a baseline evaluated once on the same rooms: every cell minus it, kept in the records file
    rand = [EpisodeRecord(label="random", scene_id=f"room-{i}", episode=0, seed=i, steps=10, path_length_m=0.5,
                          tdo=1, tcs=0.5, tdc=0, coverage=0.3, unique_instances=2) for i in range(3)]
    write_records(tmp_path / "random.jsonl", rand)
    assert screen.main([str(tmp_path), "--against", str(tmp_path / "random.jsonl"),
                        "--records", str(tmp_path / "kept.jsonl")]) == 0
    out = capsys.readouterr().out
    assert "each cell minus random (3 episodes" in out
    assert "| mask_query=false | random | Coverage (%) | 2 | 3 | +21.5 ± 6.4 |" in out
    assert "| mask_query=true | random | Coverage (%) | 2 | 3 | +31.5 ± 6.4 |" in out
    assert screen.main([str(tmp_path / "kept.jsonl")]) == 0 and "each cell minus random" in capsys.readouterr().out
    assert screen.main([str(tmp_path), "--against", str(tmp_path / "none.jsonl")]) == 2
    assert "none.jsonl: missing" in capsys.readouterr().err


def test_the_when_to_ask_script_acts_as_told(run_dir, tmp_path):
    """``scripts/when_to_ask.py --acting sampled`` scores the sampled agent's own queries (its rows
    say so), ``greedy`` the greedy one's; the agent's schedule is the one its evaluation plays."""
    import json

    from tests.helpers.scripts import load_script

    script = load_script("scripts/when_to_ask.py", "semx_when_to_ask_script")
    rows = {}
    for acting in ("greedy", "sampled"):
        out = tmp_path / f"{acting}.jsonl"
        assert script.main([str(run_dir), "--scenes", SCENES[0], "--episodes", "2", "--steps", "15", "--draws", "2",
                            "--acting", acting, "--out", str(out)]) == 0
        rows[acting] = [json.loads(line) for line in out.read_text(encoding="utf-8").splitlines()]
    assert {r["label"] for r in rows["greedy"]} == {"Phase 3 (semantic)"}
    assert {r["label"] for r in rows["sampled"]} == {"Phase 3 (semantic, sampled)"}
    # the agent's schedule per episode is the one its evaluation plays: the same query levels
    both = [r for r in _records(run_dir, "both") if r.scene_id == SCENES[0] and r.phase == 3]
    for acting, label in (("greedy", "Phase 3 (semantic)"), ("sampled", "Phase 3 (semantic, sampled)")):
        played = {r.episode: list(r.query_levels) for r in both if r.label == label}
        assert {r["episode"]: r["agent_levels"] for r in rows[acting]} == played, acting
