"""The evaluator's outputs: the tables, the per-episode records, the protocol and the figures of
an :class:`EvalResult`, written into ``<run>/eval/`` (:func:`write_outputs`), merged with the
earlier records of the same protocol.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from semx.errors import SemxError, did_you_mean
from semx.evaluation.episodes import EvalPlan
from semx.evaluation.metrics import EpisodeRecord
from semx.evaluation.tables import Table, evaluation_tables, labels_in_order, read_records, write_records, write_tables
from semx.protocols import TopDownMap

EVAL_DIR = "eval"
RECORDS_FILE = "episodes.jsonl"
PROTOCOL_FILE = "protocol.json"
COVERAGE_FIGURE_FILE = "coverage.png"
FIGURE_FILE = "trajectories.png"


@dataclass
class EvalResult:
    plan: EvalPlan
    records: list[EpisodeRecord]
    maps: dict[str, TopDownMap] = field(default_factory=dict)
    #: how many of ``records`` were not run here but taken from ``evaluate(..., known=...)``
    reused: int = 0

    def tables(self) -> list[Table]:
        """Table 1, Table 2 and, when there is a phase and a baseline, the paired comparison."""
        return evaluation_tables(self.records)



def check_figure_scenes(figure_scenes: Sequence[str] | None, plan: EvalPlan) -> None:
    for s in figure_scenes or ():
        if s not in plan.scenes:
            shown = ", ".join(plan.scenes[:6]) + (", …" if len(plan.scenes) > 6 else "")
            raise SemxError(f"--figure-scenes: {s!r} is not among the evaluated scenes "
                            f"({shown}){did_you_mean(s, plan.scenes)}")


def merge_previous(folder: str | Path, result: EvalResult) -> list[EpisodeRecord]:
    """This result's records plus earlier ones in ``folder`` made under the same protocol.

    Rows of labels evaluated now replace their earlier rows; a different protocol (scenes,
    episodes, steps, seed, visibility, detections) discards the earlier records entirely, since
    they would not be comparable.
    """
    folder = Path(folder)
    proto = folder / PROTOCOL_FILE
    if not proto.is_file():
        return list(result.records)
    try:
        previous_plan = json.loads(proto.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return list(result.records)
    if previous_plan != result.plan.to_json():
        return list(result.records)
    now = {r.label for r in result.records}
    kept = [r for r in read_records(folder / RECORDS_FILE) if r.label not in now]
    return kept + list(result.records)


def write_outputs(
    folder: str | Path,
    result: EvalResult,
    *,
    figure_scenes: Sequence[str] | None = None,
    merge: bool = True,
) -> dict[str, Any]:
    """Write tables (CSV, JSON, Markdown), ``episodes.jsonl``, ``protocol.json`` and the figure.

    Returns ``{"records": [...], "tables": [...], "files": [...]}`` with the merged records.
    """
    from semx.evaluation.plots import coverage_figure, trajectory_figure

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    records = merge_previous(folder, result) if merge else list(result.records)
    tables = evaluation_tables(records)
    files = write_tables(folder, tables)
    partial = folder / (RECORDS_FILE + ".partial")  # an interrupted write leaves the earlier records whole
    write_records(partial, records)
    os.replace(partial, folder / RECORDS_FILE)
    (folder / PROTOCOL_FILE).write_text(json.dumps(result.plan.to_json(), indent=2) + "\n", encoding="utf-8")
    files += [folder / RECORDS_FILE, folder / PROTOCOL_FILE]
    chosen = list(figure_scenes) if figure_scenes else result.plan.scenes[:4]
    check_figure_scenes(chosen, result.plan)
    if records:
        files.append(trajectory_figure(folder / FIGURE_FILE, result.maps, records, chosen, labels_in_order(records)))
        curve = coverage_figure(folder / COVERAGE_FIGURE_FILE, records, labels_in_order(records))
        if curve is not None:
            files.append(curve)
    return {"records": records, "tables": tables, "files": files}


def run_phases_present(run_dir: str | Path) -> list[int]:
    from semx.training import checkpoints as ckpt

    return sorted(ckpt.phase_checkpoints(Path(run_dir) / "checkpoints"))
