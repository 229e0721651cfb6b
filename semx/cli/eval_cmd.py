"""``semx eval``."""

from __future__ import annotations

from pathlib import Path

import typer

from semx.cli._common import app, handles_errors, not_available


@app.command("eval")
@handles_errors
def evaluate(
    run: Path = typer.Argument(..., help="Run folder to evaluate."),
    scenes: str = typer.Option("test", "--scenes", help="Scene set, ids, or glob."),
) -> None:
    """Evaluate a trained run's phase checkpoints on a set of scenes."""
    not_available("eval", "evaluation lands with the metrics and tables")
