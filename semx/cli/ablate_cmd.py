"""``semx ablate``: run an ablation grid (the paper's Table 3) on local processes or Ray."""

from __future__ import annotations

import signal
import time
from pathlib import Path
from typing import Any, Optional

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn, TimeElapsedColumn
from rich.text import Text

from semx.cli._common import EXIT_DEGRADED, app, console, err_console, handles_errors


class _EtaColumn(ProgressColumn):
    """The time left, counting down between the grid's events (a trial starting or ending)."""

    def render(self, task: Any) -> Text:
        deadline = task.fields.get("deadline")
        left = "–" if deadline is None else _clock(max(0.0, deadline - time.monotonic()))
        return Text(f"ETA {left}")


class GridProgressDisplay:
    """One bar over the grid's trials: done, running, failed and queued, with an ETA."""

    def __init__(self) -> None:
        self.progress = Progress(
            TextColumn("[bold]trials"), BarColumn(), MofNCompleteColumn(),
            TextColumn("{task.fields[counts]}"), TimeElapsedColumn(), _EtaColumn(),
            console=console, transient=False,
        )
        self.task: Any = None

    def __call__(self, p: Any) -> None:
        counts = f"done {p.done} · running {p.running} · failed {p.failed} · queued {p.queued}"
        if p.degraded:
            counts += f" · degraded {p.degraded}"
        if p.cached:
            counts += f" ({p.cached} from earlier runs)"
        deadline = None if p.eta_s is None else time.monotonic() + p.eta_s
        if self.task is None:
            self.progress.start()
            self.task = self.progress.add_task("grid", total=p.total, completed=0, counts="", deadline=None)
        self.progress.update(self.task, completed=p.done + p.failed + p.degraded, counts=counts, deadline=deadline)
        if " failed: " in p.event or " degraded: " in p.event:
            style = "red" if " failed: " in p.event else "yellow"
            self.progress.console.print(Text(p.event, style=style), soft_wrap=True)

    def stop(self) -> None:
        if self.task is not None:
            self.progress.stop()


class _Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C: stop the trials still running, keep the finished ones."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise _Terminated()


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _print_plan(result: Any) -> None:
    from rich.table import Table as RichTable

    n, k = len(result.cells), result.trials
    console.print(f"{result.grid.source}: {n} cell{'' if n == 1 else 's'}, {k} trial{'' if k == 1 else 's'}; "
                  f"output: {result.output}", soft_wrap=True, highlight=False)
    t = RichTable()
    for col in ("ID", "Input Shape", "Reward Type", "Cell", "Seeds", "Status", "Info"):
        t.add_column(col, overflow="fold", no_wrap=col == "ID")
    for cell in result.cells:
        states = [result.statuses[tr.key] for tr in cell.trials]
        summary = ", ".join(f"{states.count(s)} {s}" for s in ("completed", "degraded", "failed", "partial", "new")
                            if states.count(s))
        t.add_row(str(cell.id), str(cell.input_shape), cell.reward_type, cell.label,
                  ",".join(str(tr.seed) for tr in cell.trials), summary, cell.info)
    console.print(t)


@app.command("ablate")
@handles_errors
def ablate(
    grid: Path = typer.Argument(..., help="Ablation grid (YAML): a base spec, axes to vary, seeds, eval scenes."),
    dry_run: bool = typer.Option(False, "--dry-run", help="List the cells, their trials and what is already done; train nothing."),
    executor: str = typer.Option("local", "--executor", "-e", metavar="local|ray",
                                 help="Where trials run: `local` worker processes, or `ray` tasks."),
    workers: Optional[int] = typer.Option(
        None, "--workers", "-w", min=1,
        help="Trials at a time. local: worker processes (default: CPU cores ÷ --threads); "
        "ray: trials in flight (default: as many as the cluster's CPUs allow).",
    ),
    threads: int = typer.Option(
        1, "--threads", min=1,
        help="Torch/OpenCV threads per trial, and CPUs Ray reserves per trial (the spec's "
        "agent.torch_threads wins where set). 1 suits the small DDPG nets and one env per trial.",
    ),
    gpus_per_trial: float = typer.Option(0.0, "--gpus-per-trial", min=0.0,
                                         help="GPUs Ray reserves per trial (ray only; pair with agent.device: cuda)."),
    address: Optional[str] = typer.Option(
        None, "--address",
        help="ray: join this cluster (`auto`: the one running on this machine; `ray://HOST:10001`: "
        "Ray Client) instead of starting a local one for the run.",
    ),
    max_failures: int = typer.Option(
        1, "--max-failures", min=0,
        help="Retries of a trial that crashed or whose worker died (a spec error is not retried).",
    ),
    output_dir: Optional[Path] = typer.Option(
        None, "--output-dir", "-o", help="Grid output folder. Default: the grid's `output_dir`, else runs/ablations/<grid name>."
    ),
    set_: Optional[list[str]] = typer.Option(
        None, "--set", metavar="KEY=VALUE",
        help="Set a field in every cell, e.g. --set curriculum.0.steps=500 (repeatable; changes the trial keys).",
    ),
    include_degraded: bool = typer.Option(
        False, "--include-degraded",
        help="Count degraded trials (trained on broken inputs: a failing VLM, broken frames) in Table 3 "
        "and keep them; by default they are left out and trained again by the next run.",
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress display; print only the table."),
) -> None:
    """Run an ablation grid (the paper's Table 3): train every cell and seed, then tabulate and plot.

    Run it again to resume: finished trials are kept, and a trial cut short continues from its last checkpoint (docs/ablation.md, "Trials, keys and resuming").
    """
    display = None if quiet or dry_run else GridProgressDisplay()
    result = _run_interruptible(display, grid, overrides=set_ or (), output_dir=output_dir, executor=executor,
                                workers=workers, threads=threads, gpus_per_trial=gpus_per_trial, address=address,
                                max_failures=max_failures, dry_run=dry_run, progress=display,
                                include_degraded=include_degraded)
    if dry_run:
        _print_plan(result)
        return
    _print_result(result)


def _run_interruptible(display: GridProgressDisplay | None, grid: Path, **options: Any) -> Any:
    """``run_ablation`` with SIGTERM handled like Ctrl-C: the display stops and the exit code says which."""
    from semx.ablation import run_ablation

    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return run_ablation(grid, **options)
    except KeyboardInterrupt as err:
        if display is not None:
            display.stop()
        err_console.print("interrupted; finished trials are kept, run the same command again to go on",
                          soft_wrap=True, highlight=False)
        raise typer.Exit(143 if isinstance(err, _Terminated) else 130) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
        if display is not None:
            display.stop()


def _print_result(result: Any) -> None:
    """Table 3, what was trained and written, each failed and degraded trial (exit 1 when any
    failed, else 3 when any is degraded)."""
    from semx.evaluation.tables import to_rich

    console.print(to_rich(result.table))
    console.print(f"trained {result.trained} trial(s), {result.cached} already done, in {result.wall_s:.0f} s; "
                  f"output: {result.output}", soft_wrap=True)
    console.print("files: " + ", ".join(p.name for p in result.files), soft_wrap=True)
    failed = result.failed
    for cell, seed, key, error in failed:
        err_console.print(f"failed: cell {cell.id} ({cell.label}) seed {seed}: {error}  "
                          f"[{result.output / 'runs' / key / 'error.txt'}]", soft_wrap=True, markup=False,
                          highlight=False)
    degraded = _print_degraded(result)
    if failed:
        err_console.print(f"{len(failed)} trial(s) failed; run the same command again to retry them",
                          soft_wrap=True, highlight=False)
        raise typer.Exit(1)
    if degraded:
        raise typer.Exit(EXIT_DEGRADED)


def _print_degraded(result: Any) -> int:
    """One line per degraded trial and one of what became of them; how many there are."""
    degraded = result.degraded
    for cell, seed, key, reason in degraded:
        err_console.print(f"degraded: cell {cell.id} ({cell.label}) seed {seed}: {reason}  "
                          f"[{result.output / 'runs' / key / 'metadata.json'}]", soft_wrap=True, markup=False,
                          highlight=False)
    if degraded:
        what = ("counted in Table 3 (--include-degraded)" if result.include_degraded else
                "left out of Table 3; fix the input and run the same command again to train them again, "
                "or add --include-degraded to count them")
        err_console.print(f"{len(degraded)} trial(s) degraded (trained on broken inputs), {what}",
                          soft_wrap=True, markup=False, highlight=False)
    return len(degraded)
