"""``semx doctor``: what this machine offers semx."""

from __future__ import annotations

import platform
from typing import Any

import typer
from rich.table import Table

from semx.cli._common import app, console, handles_errors
from semx.cli.plugins_cmd import print_broken, status_cells
from semx.registry import Registry


def _versions() -> list[tuple[str, str]]:
    from importlib import metadata

    out = [("python", platform.python_version())]
    for dist in ("semx", "torch", "pybullet", "gymnasium", "numpy", "opencv-python-headless", "openai",
                 "stable-baselines3", "sb3-contrib"):  # the last two: agent.algo ppo, maskable-ppo, qrdqn
        try:
            out.append((dist, metadata.version(dist)))
        except metadata.PackageNotFoundError:
            out.append((dist, "not installed"))
    return out


def _renderer_cell(report: Any) -> str:
    if not report.ok:
        return f"[yellow]unavailable[/yellow] {report.detail}"
    cell = f"[green]available[/green] {report.detail}; probe room at 320x240: {report.ms_per_frame:.1f} ms/frame"
    if report.matches is not None:
        verdict = "[green]matches TinyRenderer[/green]" if report.matches else "[red]differs from TinyRenderer[/red]"
        cell += f"; {verdict} ({report.match_detail})"
    return cell


@app.command("doctor")
@handles_errors
def doctor(
    plugins: bool = typer.Option(True, "--plugins/--no-plugins", help="Also import and check every plugin."),
) -> None:
    """Report renderers (TinyRenderer / EGL: a probe room's rate, and whether EGL matches
    TinyRenderer), what `auto` picks, torch threads and devices, and plugin status."""
    import torch

    from semx.scenes.probe import auto_choices, probe_renderers

    table = Table("check", "result", title="semx doctor")
    for name, version in _versions():
        table.add_row(name, version)
    for report in probe_renderers():
        table.add_row(f"renderer {report.name}", _renderer_cell(report))
    for line in auto_choices():
        size, reason = line.split(": ", 1)
        table.add_row(f"auto at {size}", reason)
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
