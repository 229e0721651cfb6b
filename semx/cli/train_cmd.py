"""``semx train``: run a spec's curriculum into a run folder, or resume one."""

from __future__ import annotations

import signal
import sys
from pathlib import Path
from typing import Any, Optional

import typer

from semx.cli._common import EXIT_DEGRADED, app, console, err_console, handles_errors
from semx.errors import SemxError


def _warn(text: str) -> None:
    err_console.print(text, soft_wrap=True, markup=False, highlight=False)


def _signal_name(signum: int | None) -> str:
    return "Ctrl-C (SIGINT)" if signum in (None, signal.SIGINT) else signal.Signals(signum).name


def _exit_code(signum: int | None) -> int:
    return 130 if signum in (None, signal.SIGINT) else 143


@app.command("train")
@handles_errors
def train(
    spec: Optional[Path] = typer.Argument(
        None, help="Run spec (YAML). Default: the built-in quickstart (examples/quickstart.yaml)."
    ),
    resume: Optional[str] = typer.Option(
        None, "--resume", metavar="RUN",
        help="Continue a run (its folder, or its name under --output-dir) from its last good checkpoint.",
    ),
    name: Optional[str] = typer.Option(
        None, "--name", help="Run name, the folder under --output-dir. Default: spec `name`, else <spec>-<time>."
    ),
    output_dir: Optional[Path] = typer.Option(
        None, "--output-dir", help="Folder that holds run folders. Default: the spec's `output_dir` (runs)."
    ),
    set_: Optional[list[str]] = typer.Option(
        None, "--set", metavar="KEY=VALUE",
        help="Override a spec field, e.g. --set agent.batch_size=64 (repeatable; not with --resume).",
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress display; print only the summary."),
) -> None:
    """Train an agent through the spec's curriculum phases, writing a run folder."""
    from semx.cli._display import ProgressDisplay, print_summary
    from semx.evaluation.ahead import EvalAhead
    from semx.training.run_training import train as run_training

    if resume is not None:
        clashes = [o for o, v in (("SPEC", spec), ("--set", set_), ("--name", name)) if v]
        if clashes:
            raise SemxError(f"--resume continues a run with its saved spec; drop {', '.join(clashes)}")
    display = None if quiet else ProgressDisplay()
    summary = spec is None and resume is None  # the built-in quickstart ends with its Table-1 summary
    # its baselines and its phases but the last are evaluated on a spare core while it trains
    ahead = EvalAhead() if summary else None
    try:
        try:
            run = run_training(spec, resume=resume, name=name, output_dir=output_dir, overrides=set_ or (),
                               callbacks=[c for c in (display, ahead) if c is not None], warn=_warn)
        finally:
            if display is not None:
                display.progress.stop()
        degraded = _report(run)
        if summary:
            print_summary(run.path, quiet, known=ahead.result() if ahead is not None else None)
    finally:
        if ahead is not None:
            ahead.close()
    if degraded:
        _report_degraded(run.path, degraded)


def _report(run: Any) -> str | None:
    """Print how the session ended; exit non-zero when it did not complete. Returns the
    ``degraded_reason`` of a run that completed with broken inputs (exit code 3 after the rest)."""
    if run.stopped_at_once is not None:
        _report_stopped_at_once(run)
    if run.already_complete:
        console.print(f"{run.path}: all {len(run.spec.curriculum)} phases are already trained.", soft_wrap=True)
        _print_next(run.path)
        if run.folder.status == "degraded":
            _report_degraded(run.path, str(run.folder.read_metadata().get("degraded_reason", "")))
        raise typer.Exit(0)
    result = run.result
    if result.error:
        kept = [p.name for p in run.step_checkpoints()]
        print(f"error: training stopped at step {result.global_step}: {result.error.rsplit(' at step', 1)[0]}; "
              f"checkpoint {kept[-1] if kept else '(none)'} holds the last good state (before that update); "
              f"lower the learning rates or check the rewards before resuming", file=sys.stderr)
        raise typer.Exit(1)
    if result.interrupted and result.imitation_stopped is not None:
        total = run.spec.agent.imitation.steps if run.spec.agent.imitation is not None else "?"
        console.print(f"stopped during the imitation, after {result.imitation_stopped} of its {total} steps; "
                      "no checkpoint written: a resume imitates again from its first step", soft_wrap=True)
        console.print(f"continue with: semx train --resume {run.path}", soft_wrap=True)
        raise typer.Exit(_exit_code(run.signum))
    if result.interrupted:
        console.print(f"stopped at step {result.global_step}; checkpoint written in {run.folder.checkpoints}",
                      soft_wrap=True)
        console.print(f"continue with: semx train --resume {run.path}", soft_wrap=True)
        raise typer.Exit(_exit_code(run.signum))
    session = result.global_step - run.start_step  # a resumed run's rate counts only this session's steps
    total = f", {result.global_step} in all" if run.start_step else ""
    console.print(f"trained {session} steps in {result.wall_s:.0f} s "
                  f"({session / max(result.wall_s, 1e-9):.1f} steps/s){total}, "
                  f"{result.episodes} episodes", soft_wrap=True)
    _print_next(run.path)
    return str(result.degraded_reason) if result.degraded_reason else None


def _report_degraded(path: Path, reason: str) -> None:
    """The one line of a run whose inputs were broken, then exit code 3."""
    print(f"degraded: {reason}; the run is marked degraded in {path / 'metadata.json'} (exit code "
          f"{EXIT_DEGRADED}): fix the input, or raise the limit in the spec, and train again", file=sys.stderr)
    raise typer.Exit(EXIT_DEGRADED)


def _report_stopped_at_once(run: Any) -> None:
    stop, step = run.stopped_at_once, run.global_step
    who = _signal_name(stop.signum)
    if stop.checkpoint is not None:
        line = (f"stopped at once by a second {who} at step {step}: checkpoint {stop.checkpoint.name} "
                f"written; continue with: semx train --resume {run.path}")
    else:
        kept = run.step_checkpoints()
        since = f"{kept[-1].name}, {step - int(kept[-1].stem.split('-')[1])} steps back" if kept else \
            "the start of the run"
        line = (f"stopped at once by a second {who} at step {step}: no checkpoint written "
                f"({stop.why_not}); continue from {since} with: semx train --resume {run.path}")
    console.print(line, soft_wrap=True, markup=False, highlight=False)
    raise typer.Exit(_exit_code(stop.signum))


def _print_next(path: Path) -> None:
    console.print(f"run folder: {path}", soft_wrap=True)
    console.print(f"evaluate it: semx eval {path} --scenes test", soft_wrap=True)
