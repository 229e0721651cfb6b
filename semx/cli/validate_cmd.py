"""``semx validate``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.text import Text

from semx.cli._common import app, console, handles_errors
from semx.errors import SpecError, shorten
from semx.registry import Registry, spec_plugin_problems
from semx.spec import RunSpec, load_spec

#: phases named on the ok line; the rest are counted
OK_LINE_PHASES = 10


def ok_line(spec: Path | str, run_spec: RunSpec) -> Text:
    """``ok FILE: N phases: a (10 steps), ...``, bounded however long the names and lists are."""
    phases = run_spec.curriculum
    named = ", ".join(f"{shorten(p.name, 40)} ({p.steps} steps)" for p in phases[:OK_LINE_PHASES])
    if len(phases) > OK_LINE_PHASES:
        named += f", ... and {len(phases) - OK_LINE_PHASES} more"
    return Text.assemble(("ok", "green"), f" {shorten(str(spec), 200, middle=True)}: {len(phases)} phases: {named}")


@app.command("validate")
@handles_errors
def validate(
    spec: Path = typer.Argument(..., help="Run spec (YAML) to check."),
    set_: Optional[list[str]] = typer.Option(
        None, "--set", metavar="KEY=VALUE", help="Override a field, e.g. --set agent.batch_size=64 (repeatable)."
    ),
    plugins: bool = typer.Option(
        True, "--plugins/--no-plugins",
        help="Also load each named plugin, validate its params, build it with them and check the "
        "instance, and resolve every scene selector.",
    ),
) -> None:
    """Check a spec: every field, every cross-field rule, the output folder, each plugin's own
    params and instance, and every scene selector."""
    run_spec = load_spec(spec, set_ or ())
    from semx.training.run_folder import check_output_dir

    check_output_dir(run_spec.output_dir, str(spec), "output_dir")
    if plugins:
        problems = spec_plugin_problems(run_spec, Registry(), source=str(spec), build=True)
        if problems:
            raise SpecError(problems)
    console.print(ok_line(spec, run_spec), soft_wrap=True)
