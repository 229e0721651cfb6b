"""``semx doctor``: what this machine offers semx."""

from __future__ import annotations

import platform

import typer
from rich.table import Table

from semx.cli._common import app, console, handles_errors
from semx.cli.plugins_cmd import print_broken, status_cells
from semx.registry import Registry


def _versions() -> list[tuple[str, str]]:
    from importlib import metadata

    out = [("python", platform.python_version())]
    for dist in ("semx", "torch", "pybullet", "gymnasium", "numpy", "opencv-python-headless", "openai"):
        try:
            out.append((dist, metadata.version(dist)))
        except metadata.PackageNotFoundError:
            out.append((dist, "not installed"))
    return out


@app.command("doctor")
@handles_errors
def doctor(
    plugins: bool = typer.Option(True, "--plugins/--no-plugins", help="Also import and check every plugin."),
) -> None:
    """Report renderers (TinyRenderer / EGL), torch threads and devices, and plugin status."""
    import torch

    from semx.scenes.rendering import probe_renderers

    table = Table("check", "result", title="semx doctor")
    for name, version in _versions():
        table.add_row(name, version)
    for name, (ok, detail) in probe_renderers().items():
        table.add_row(f"renderer {name}", ("[green]available[/green] " if ok else "[yellow]unavailable[/yellow] ") + detail)
    table.add_row("torch threads", f"{torch.get_num_threads()} intra-op, {torch.get_num_interop_threads()} inter-op")
    table.add_row("torch cuda", torch.cuda.get_device_name(0) if torch.cuda.is_available() else "not available (CPU only)")
    console.print(table)
    if plugins:
        ptable = Table("kind", "name", "distribution", "status", title="plugins")
        statuses = Registry().check()
        for status in statuses:
            ptable.add_row(*status_cells(status))
        console.print(ptable)
        print_broken(statuses)
