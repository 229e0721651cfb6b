"""``semx plugins list|check``."""

from __future__ import annotations

from typing import Optional

import typer
from rich.table import Table

from semx.cli._common import app, console, handles_errors
from semx.registry import KINDS, Registry

plugins_app = typer.Typer(help="Installed plugins: scenes, reward layers, detectors, VLM backends.",
                          no_args_is_help=True)
app.add_typer(plugins_app, name="plugins")

KIND_HELP = f"Only this kind: {', '.join(KINDS)}."


@plugins_app.command("list")
@handles_errors
def list_plugins(kind: Optional[str] = typer.Option(None, "--kind", help=KIND_HELP)) -> None:
    """List discovered plugins with their distribution and version (nothing is imported)."""
    reg = Registry()
    table = Table("kind", "name", "distribution", "version", "entry point")
    for info in reg.available(kind):
        table.add_row(info.kind, info.name, info.dist, info.version, info.value)
    console.print(table)


@plugins_app.command("check")
@handles_errors
def check_plugins(kind: Optional[str] = typer.Option(None, "--kind", help=KIND_HELP)) -> None:
    """Import every plugin and check it honours its protocol; exit 1 if any is broken."""
    reg = Registry()
    table = Table("kind", "name", "distribution", "status")
    broken = 0
    for status in reg.check(kind):
        info = status.info
        if status.ok:
            table.add_row(info.kind, info.name, f"{info.dist} {info.version}", "[green]ok[/green]")
        else:
            broken += 1
            table.add_row(info.kind, info.name, f"{info.dist} {info.version}", f"[red]{status.error}[/red]")
    console.print(table)
    if broken:
        raise typer.Exit(1)
