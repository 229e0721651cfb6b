"""``semx report``: one Markdown or HTML page about a run."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from semx.cli._common import app, console, handles_errors


@app.command("report")
@handles_errors
def report(
    run: Path = typer.Argument(..., help="Run folder (or run name under runs/)."),
    fmt: str = typer.Option("md", "--format", "-f", help="md (PNGs in report_files/) or html (one file, images embedded)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output file (default RUN/report.md or .html)."),
) -> None:
    """Write a self-contained report: spec, metadata, training curves, eval tables and figures."""
    from semx.evaluation.report import write_report

    folder = run
    if not (run / "spec.yaml").is_file() and (Path("runs") / run / "spec.yaml").is_file():
        folder = Path("runs") / run
    path = write_report(folder, fmt=fmt, out=out)
    console.print(f"report written: [bold]{path}[/bold]")
