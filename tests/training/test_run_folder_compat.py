"""A run folder written by semx 0.1.0 before the package layout changed (``tests/data/run-0.1.0``:
interrupted at step 30 of 40, in its second phase) still resumes and evaluates."""

import json
import shutil
from pathlib import Path

from typer.testing import CliRunner

from semx.cli import app

DATA = Path(__file__).resolve().parents[1] / "data" / "run-0.1.0"


def test_a_run_folder_of_0_1_0_resumes_and_evaluates(tmp_path):
    run = tmp_path / "old-format"
    shutil.copytree(DATA, run)
    runner = CliRunner()
    result = runner.invoke(app, ["train", "--resume", str(run), "--quiet"])
    assert result.exit_code == 0, result.output
    meta = json.loads((run / "metadata.json").read_text())
    assert (meta["status"], meta["global_step"], meta["phases_completed"]) == ("completed", 40, 2)
    assert sorted(p.name for p in (run / "checkpoints").glob("phase-*.pt")) == ["phase-1.pt", "phase-2.pt"]
    result = runner.invoke(app, ["eval", str(run), "--episodes", "1", "--steps", "5", "--quiet"])
    assert result.exit_code == 0, result.output
    records = (run / "eval" / "episodes.jsonl").read_text().splitlines()
    assert {json.loads(line)["label"] for line in records} == {"Phase 1 (geometric)", "Phase 2 (object-aware)"}
