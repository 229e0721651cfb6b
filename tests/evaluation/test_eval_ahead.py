"""The closing summary's episodes run on a spare core while the run trains (semx.evaluation.ahead):
the summary's records and files are those of a summary that ran every episode itself."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import pytest
import yaml

from semx.evaluation.ahead import EvalAhead
from semx.evaluation.evaluator import EVAL_DIR, RECORDS_FILE, summary_tables
from semx.evaluation.metrics import EpisodeRecord
from semx.training.events import Callback
from semx.training.run_training import train

#: the only fields of a record that may differ between two runs of the same episode
TIMING = {"wall_s", "steps_per_s"}


class _WaitForAhead(Callback):
    """At each phase end, wait (up to a minute) until the work ahead has caught up, so that the
    test sees episodes run ahead however fast the tiny run trains."""

    def __init__(self, ahead: EvalAhead):
        self.ahead = ahead

    def on_phase_end(self, trainer, phase_index):
        deadline = time.monotonic() + 60
        while (self.ahead.stats.done < self.ahead.stats.queued and self.ahead.stats.error is None
               and time.monotonic() < deadline):
            time.sleep(0.05)


def _spec(tmp: Path, tiny_quickstart) -> Path:
    path = tiny_quickstart(tmp)
    data = yaml.safe_load(path.read_text())
    data["eval"] = {"scenes": "boxes-01,boxes-02,boxes-03", "episodes": 2, "max_steps": 12,
                    "baselines": [{"name": "random"}, {"name": "frontier"}]}
    path.write_text(yaml.safe_dump(data))
    return path


def _records(run: Path) -> list[EpisodeRecord]:
    import json

    return [EpisodeRecord.from_json(json.loads(line))
            for line in (run / EVAL_DIR / RECORDS_FILE).read_text().splitlines()]


def _same(a: list[EpisodeRecord], b: list[EpisodeRecord]) -> None:
    assert [(r.label, r.scene_id, r.episode) for r in a] == [(r.label, r.scene_id, r.episode) for r in b]
    for x, y in zip(a, b):
        for f in dataclasses.fields(EpisodeRecord):
            if f.name not in TIMING:
                assert getattr(x, f.name) == getattr(y, f.name), (x.label, x.scene_id, x.episode, f.name)


@pytest.fixture(scope="module")
def trained(tmp_path_factory, tiny_quickstart):
    """A tiny run trained with the work ahead on (waited for at each phase end), its result, and
    the records of the same summary run without it."""
    tmp = tmp_path_factory.mktemp("ahead")
    ahead = EvalAhead(min_cpus=1)
    run = train(_spec(tmp, tiny_quickstart), name="tiny", output_dir=tmp / "runs",
                callbacks=[ahead, _WaitForAhead(ahead)], handle_signals=False)
    known = ahead.result()
    summary_tables(run.path, workers=0)
    alone = _records(run.path)
    return run.path, ahead, known, alone


def test_the_baselines_and_every_phase_but_the_last_run_ahead(trained):
    _, ahead, known, _ = trained
    assert ahead.stats.error is None
    # 2 baselines and phases 1-2, each on 3 scenes x 1 pose (the summary's quick protocol)
    assert ahead.stats.labels == ["random", "frontier", "Phase 1 (geometric)", "Phase 2 (object-aware)"]
    assert ahead.stats.done == ahead.stats.queued == 4 * 3
    assert known is not None and len(known.records) == 12
    assert sorted(known.maps) == ["boxes-01", "boxes-02", "boxes-03"]


@pytest.mark.parametrize("workers", [0, 2])
def test_a_summary_with_the_episodes_run_ahead_writes_the_records_of_one_without(trained, workers):
    run, _, known, alone = trained
    tables = summary_tables(run, workers=workers, known=known)
    _same(alone, _records(run))
    assert "(12 of its 15 episodes while training)" in tables[0].note
    assert (run / EVAL_DIR / "trajectories.png").is_file()


def test_episodes_of_another_protocol_are_run_again(trained):
    run, _, known, alone = trained
    assert known is not None
    other = dataclasses.replace(known, plan=dataclasses.replace(known.plan, max_steps=11))
    tables = summary_tables(run, workers=0, known=other)
    assert "while training" not in tables[0].note
    _same(alone, _records(run))


def test_a_worker_that_dies_ahead_leaves_the_summary_to_run_everything(tmp_path, tiny_quickstart):
    class KillAhead(Callback):
        def __init__(self, ahead):
            self.ahead = ahead

        def on_phase_start(self, trainer, phase_index):
            if phase_index == 0:
                self.ahead._pool.procs[0].kill()

    ahead = EvalAhead(min_cpus=1)
    run = train(_spec(tmp_path, tiny_quickstart), name="tiny", output_dir=tmp_path / "runs",
                callbacks=[ahead, KillAhead(ahead), _WaitForAhead(ahead)], handle_signals=False)
    assert run.result is not None and run.result.completed  # training never noticed
    known = ahead.result()
    assert ahead.stats.error is not None and "eval worker 0 stopped" in ahead.stats.error
    summary_tables(run.path, workers=0, known=known)
    assert len(_records(run.path)) == 5 * 3


def test_it_stays_off_without_a_spare_core(tmp_path, tiny_quickstart):
    ahead = EvalAhead(min_cpus=10_000)
    train(_spec(tmp_path, tiny_quickstart), name="tiny", output_dir=tmp_path / "runs", callbacks=[ahead],
          handle_signals=False)
    assert ahead.result() is None and ahead.stats.queued == 0
