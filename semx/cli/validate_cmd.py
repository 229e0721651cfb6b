"""``semx validate``."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from semx.cli._common import app, console, handles_errors
from semx.errors import SpecError
from semx.registry import Registry, spec_plugin_problems
from semx.spec import load_spec


@app.command("validate")
@handles_errors
def validate(
    spec: Path = typer.Argument(..., help="Run spec (YAML) to check."),
    set_: Optional[List[str]] = typer.Option(
        None, "--set", metavar="KEY=VALUE", help="Override a field, e.g. --set agent.batch_size=64 (repeatable)."
    ),
    plugins: bool = typer.Option(
        True, "--plugins/--no-plugins", help="Also load each named plugin and validate its params."
    ),
) -> None:
    """Check a spec: every field, every cross-field rule, and each plugin's own params."""
    run_spec = load_spec(spec, set_ or ())
    if plugins:
        problems = spec_plugin_problems(run_spec, Registry(), source=str(spec))
        if problems:
            raise SpecError(problems)
    phases = ", ".join(f"{p.name} ({p.steps} steps)" for p in run_spec.curriculum)
    console.print(f"[green]ok[/green] {spec}: {len(run_spec.curriculum)} phases: {phases}")
