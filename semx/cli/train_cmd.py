"""``semx train``: run a spec's curriculum into a run folder, or resume one."""

from __future__ import annotations

import signal
import time
from importlib import resources
from pathlib import Path
from typing import Any, List, Optional

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from semx.cli._common import app, check_output_dir, console, default_run_name, err_console, handles_errors
from semx.errors import SemxError, SpecError


def quickstart_path() -> Path:
    """The quickstart spec shipped inside the package."""
    return Path(str(resources.files("semx") / "examples" / "quickstart.yaml"))


class ProgressDisplay:
    """A rich progress bar per phase: steps, steps/s, episode return, collisions, VLM queries, ETA."""

    def __init__(self, trainer: Any):
        self.progress = Progress(
            TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("{task.fields[rate]:>8}"), TimeRemainingColumn(),
            TextColumn("{task.fields[stats]}"), console=console, transient=False,
        )
        self.task = None
        self.t_last = 0.0

    # semx.train.Callback's methods, duck-typed so `semx --help` need not import torch
    def on_train_start(self, trainer: Any) -> None:
        self.progress.start()

    def on_phase_start(self, trainer: Any, phase_index: int) -> None:
        phase = trainer.spec.curriculum[phase_index]
        label = f"Phase {phase_index + 1}/{len(trainer.spec.curriculum)} {phase.name}"
        self.task = self.progress.add_task(label, total=phase.steps, completed=trainer.phase_step,
                                           rate="", stats="")
        self.t0, self.s0 = time.perf_counter(), trainer.phase_step
        self.ret, self.collisions, self.queries, self.episodes = None, 0, 0, 0

    def on_step(self, trainer: Any, event: Any) -> bool:
        res = event.result
        self.collisions += int(res.collided)
        self.queries += int(res.vlm_queried)
        if res.episode is not None:
            self.ret, self.episodes = res.episode.reward, self.episodes + 1
        now = time.perf_counter()
        if now - self.t_last > 0.25 or event.phase_step == event.phase_steps:
            self.t_last = now
            rate = (event.phase_step - self.s0) / max(now - self.t0, 1e-9)
            ret = "–" if self.ret is None else f"{self.ret:.2f}"
            stats = f"ep {self.episodes} · return {ret} · collisions {self.collisions} · VLM {self.queries}"
            self.progress.update(self.task, completed=event.phase_step, rate=f"{rate:.1f}/s", stats=stats)
        return True

    def on_phase_end(self, trainer: Any, phase_index: int) -> None:
        pass

    def on_train_end(self, trainer: Any, result: Any) -> None:
        self.progress.stop()


class StopOnSignal:
    """SIGINT/SIGTERM ask the run to stop after the current step (a checkpoint is then written).

    A second signal restores the default handler, so pressing Ctrl-C twice ends at once."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.previous: dict[int, Any] = {}

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self.previous[sig] = signal.signal(sig, self._handle)

    def restore(self) -> None:
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)

    def _handle(self, signum: int, frame: Any) -> None:
        self.signum = signum
        self.restore()

    def on_train_start(self, trainer: Any) -> None: ...
    def on_phase_start(self, trainer: Any, phase_index: int) -> None: ...
    def on_phase_end(self, trainer: Any, phase_index: int) -> None: ...
    def on_train_end(self, trainer: Any, result: Any) -> None: ...

    def on_step(self, trainer: Any, event: Any) -> bool:
        return self.signum is None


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
    set_: Optional[List[str]] = typer.Option(
        None, "--set", metavar="KEY=VALUE",
        help="Override a spec field, e.g. --set agent.batch_size=64 (repeatable; not with --resume).",
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress display; print only the summary."),
) -> None:
    """Train an agent through the spec's curriculum phases, writing a run folder."""
    from semx.registry import Registry, spec_plugin_problems
    from semx.runs import RunFolder, prepare_resume, run_callbacks, vlm_stats
    from semx.spec import load_spec
    from semx.train import Trainer

    if resume is not None:
        clashes = [o for o, v in (("SPEC", spec), ("--set", set_), ("--name", name)) if v]
        if clashes:
            raise SemxError(f"--resume continues a run with its saved spec; drop {', '.join(clashes)}")
        run = RunFolder.find(resume, output_dir or "runs")
        run_spec = run.load_spec()
        source = str(run.spec_path)
    else:
        source_path = spec if spec is not None else quickstart_path()
        run_spec = load_spec(source_path, set_ or ())
        source = str(source_path)
    problems = spec_plugin_problems(run_spec, Registry(), source=source)
    if problems:
        raise SpecError(problems)

    if resume is None:
        run_name = name or default_run_name(run_spec.name, str(spec) if spec else None)
        check_output_dir(*((output_dir, "--output-dir", "") if output_dir else (run_spec.output_dir, source, "output_dir")))
        run = RunFolder.new(run_spec, run_name, output_dir)
    # builds the env: a bad scene or plugin fails here, before any folder is written
    trainer = Trainer(run_spec, run_dir=str(run.path))
    resumed_from = None
    running = False  # metadata.json says "running": a crash must not leave it so
    try:
        if resume is None:
            run = RunFolder.create(run_spec, run_name, output_dir, checked=True)
        else:
            skipped: list[tuple[Path, str]] = []
            resumed_from = prepare_resume(run, trainer, skipped)
            for _, reason in skipped:
                err_console.print(f"warning: {reason}; using the previous checkpoint", soft_wrap=True,
                                  markup=False, highlight=False)
            if trainer.completed:
                console.print(f"{run.path}: all {len(run_spec.curriculum)} phases are already trained.", soft_wrap=True)
                _print_next(run.path)
                return
        stopper = StopOnSignal()
        callbacks: list[Any] = run_callbacks(run, run_spec, purge_step=trainer.global_step if resume is not None else None)
        if not quiet:
            callbacks.append(ProgressDisplay(trainer))
        callbacks.append(stopper)
        trainer.callbacks = callbacks
        run.write_metadata(run_spec, trainer, status="running")
        running = True
        start_step = trainer.global_step
        if resumed_from is not None:
            err_console.print(f"resuming {run.path} from {resumed_from.name}: phase "
                              f"{trainer.phase_index + 1}, step {trainer.phase_step} of the phase, "
                              f"{trainer.global_step} in all", soft_wrap=True)
        stopper.install()
        try:
            result = trainer.run()
        finally:
            stopper.restore()
        status = "completed" if result.completed else "interrupted"
        run.write_metadata(run_spec, trainer, status=status, global_step=result.global_step,
                           phases_completed=result.phase_index, episodes=result.episodes,
                           vlm_stats=vlm_stats(trainer))
        running = False
    except BaseException as err:
        if running:  # died mid-run (a bug, a full disk, a second Ctrl-C): say so, then re-raise
            try:
                run.write_metadata(run_spec, trainer, status="failed", error=type(err).__name__,
                                   global_step=trainer.global_step, vlm_stats=vlm_stats(trainer))
            except Exception:  # noqa: BLE001 - the original error is the one to report
                pass
        raise
    finally:
        trainer.close()

    if result.interrupted:
        console.print(f"stopped at step {result.global_step}; checkpoint written in {run.checkpoints}", soft_wrap=True)
        console.print(f"continue with: semx train --resume {run.path}", soft_wrap=True)
        raise typer.Exit(130 if stopper.signum in (None, signal.SIGINT) else 143)
    session = result.global_step - start_step  # a resumed run's rate counts only this session's steps
    total = f", {result.global_step} in all" if start_step else ""
    console.print(f"trained {session} steps in {result.wall_s:.0f} s "
                  f"({session / max(result.wall_s, 1e-9):.1f} steps/s){total}, "
                  f"{result.episodes} episodes", soft_wrap=True)
    _print_next(run.path)
    if spec is None and resume is None:  # the built-in quickstart ends with its Table-1 summary
        __import__("semx.cli.eval_cmd", fromlist=["print_summary"]).print_summary(run.path, quiet)


def _print_next(path: Path) -> None:
    console.print(f"run folder: {path}", soft_wrap=True)
    console.print(f"evaluate it: semx eval {path} --scenes test", soft_wrap=True)
