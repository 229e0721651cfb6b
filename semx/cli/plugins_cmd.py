"""``semx plugins list|check``."""

from __future__ import annotations

from typing import Iterable, Optional

import typer
from rich.markup import escape
from rich.table import Table
from rich.text import Text

from semx.cli._common import app, console, handles_errors
from semx.registry import KINDS, PluginStatus, Registry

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
        table.add_row(*(escape(v) for v in (info.kind, info.name, info.dist, info.version, info.value)))
    console.print(table)


@plugins_app.command("check")
@handles_errors
def check_plugins(kind: Optional[str] = typer.Option(None, "--kind", help=KIND_HELP)) -> None:
    """Import every plugin, build it with its default params and check the class and the
    instance honour the protocol; exit 1 if any is broken."""
    reg = Registry()
    table = Table("kind", "name", "distribution", "status")
    broken = 0
    statuses = reg.check(kind)
    for status in statuses:
        broken += not status.ok
        table.add_row(*status_cells(status))
    console.print(table)
    print_broken(statuses)
    if broken:
        raise typer.Exit(1)


def status_cells(status: PluginStatus) -> tuple[str, str, str, str]:
    """A plugin check as table cells, every text escaped (an origin holds ``[semx.scenes]``).
    A broken plugin's cell says so; its error follows the table (:func:`print_broken`)."""
    info = status.info
    if status.ok:
        state = "[green]ok[/green]" + (f" [yellow]({escape(status.note)})[/yellow]" if status.note else "")
    else:
        state = "[red]broken[/red] (see below)"
    return escape(info.kind), escape(info.name), escape(f"{info.dist} {info.version}"), state


def print_broken(statuses: Iterable[PluginStatus]) -> None:
    """One unwrapped line per broken plugin, ``kind name: error``, as plain text."""
    for status in statuses:
        if not status.ok:
            console.print(Text(f"{status.info.kind} {status.info.name}: {status.error}", style="red"),
                          soft_wrap=True)
