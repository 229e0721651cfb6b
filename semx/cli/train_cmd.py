"""``semx train``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from semx.cli._common import app, handles_errors, not_available


@app.command("train")
@handles_errors
def train(
    spec: Optional[Path] = typer.Argument(None, help="Run spec (YAML). Default: the built-in quickstart."),
) -> None:
    """Train an agent through the spec's curriculum phases."""
    not_available("train", "training lands with the DDPG curriculum")
