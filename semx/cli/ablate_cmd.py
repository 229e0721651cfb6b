"""``semx ablate``."""

from __future__ import annotations

from pathlib import Path

import typer

from semx.cli._common import app, handles_errors, not_available


@app.command("ablate")
@handles_errors
def ablate(
    grid: Path = typer.Argument(..., help="Ablation grid (YAML): a base spec and the axes to vary."),
) -> None:
    """Run an ablation grid (the paper's Table 3) and tabulate it."""
    not_available("ablate", "the ablation grid runner lands with the executors")
