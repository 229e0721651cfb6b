"""``semx train``: run a spec's curriculum into a run folder, or resume one."""

from __future__ import annotations

import signal
import sys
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

    # semx.training.trainer.Callback's methods, duck-typed so `semx --help` need not import torch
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

    The first signal also makes a VLM request that waits give up at once
    (:func:`semx.vlm.cancel_requests`), so the step ends within a fraction of a second. Each
    further signal raises :class:`semx.training.trainer.StopNow` wherever the run is, and ``semx train``
    stops at once (see :func:`_stop_at_once`); while :attr:`muted` (the last small writes) a
    signal is only counted. A signal that arrives ignored (``SIG_IGN``: a job started in the
    background of a non-interactive shell inherits SIGINT so) is left ignored, as the shell
    meant; SIGTERM then stops the run."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.count = 0
        self.muted = False
        self.previous: dict[int, Any] = {}
        self.ignored: list[int] = []

    def install(self) -> None:
        from semx.vlm import clear_cancel

        clear_cancel()
        for sig in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(sig) is signal.SIG_IGN:
                self.ignored.append(sig)
                continue
            self.previous[sig] = signal.signal(sig, self._handle)

    def restore(self) -> None:
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        self.previous = {}

    def _handle(self, signum: int, frame: Any) -> None:
        from semx.training.trainer import StopNow
        from semx.vlm import cancel_requests

        self.count += 1
        if self.signum is None:
            self.signum = signum
            cancel_requests()
            return
        if not self.muted:
            raise StopNow(signum)

    def on_train_start(self, trainer: Any) -> None: ...
    def on_phase_start(self, trainer: Any, phase_index: int) -> None: ...
    def on_phase_end(self, trainer: Any, phase_index: int) -> None: ...
    def on_train_end(self, trainer: Any, result: Any) -> None: ...

    def on_step(self, trainer: Any, event: Any) -> bool:
        return self.signum is None


#: a checkpoint up to this size is still written when a second signal stops the run at once
QUICK_CHECKPOINT_BYTES = 64 * 2**20


def _signal_name(signum: int | None) -> str:
    return "Ctrl-C (SIGINT)" if signum in (None, signal.SIGINT) else signal.Signals(signum).name


def _stop_at_once(run: Any, spec: Any, trainer: Any, callbacks: list[Any], stopper: StopOnSignal,
                  stop: BaseException) -> int:
    """A second signal: write a checkpoint if one is consistent and quick, mark the run
    interrupted, keep the VLM counters, print one line; the exit code."""
    from semx.training import checkpoints as ckpt
    from semx.training.runs import CheckpointCallback, estimate_checkpoint_bytes, health_metadata, save_vlm_state, vlm_stats
    from semx.training.trainer import StopNow

    for cb in callbacks:
        if isinstance(cb, ProgressDisplay):
            cb.progress.stop()
    saver = next(cb for cb in callbacks if isinstance(cb, CheckpointCallback))
    written, why_not = None, ""
    if saver.writing:
        why_not = "the signal came while a checkpoint was being written"
        saver.writing = False
    elif not trainer.between_steps:
        why_not = "the signal came in the middle of a step"
    elif saver.last_saved == trainer.global_step:
        written = ckpt.step_checkpoints(run.checkpoints)[-1]
    elif estimate_checkpoint_bytes(trainer) > QUICK_CHECKPOINT_BYTES:
        why_not = f"a checkpoint of this run is about {estimate_checkpoint_bytes(trainer) / 2**20:.0f} MB"
    else:
        try:
            written = saver.save(trainer)
        except StopNow:
            why_not = "a further signal cut its checkpoint short"
    stopper.muted = True  # the last writes take milliseconds
    save_vlm_state(run, trainer)
    run.write_metadata(spec, trainer, status="interrupted", stopped="at once", global_step=trainer.global_step,
                       phases_completed=trainer.phase_index,
                       checkpoint=written.name if written else None, vlm_stats=vlm_stats(trainer),
                       **health_metadata(trainer))
    who = _signal_name(getattr(stop, "signum", None))
    if written is not None:
        line = (f"stopped at once by a second {who} at step {trainer.global_step}: checkpoint {written.name} "
                f"written; continue with: semx train --resume {run.path}")
    else:
        kept = ckpt.step_checkpoints(run.checkpoints)
        since = f"{kept[-1].name}, {trainer.global_step - int(kept[-1].stem.split('-')[1])} steps back" if kept else \
            "the start of the run"
        line = (f"stopped at once by a second {who} at step {trainer.global_step}: no checkpoint written "
                f"({why_not}); continue from {since} with: semx train --resume {run.path}")
    console.print(line, soft_wrap=True, markup=False, highlight=False)
    return 130 if getattr(stop, "signum", None) in (None, signal.SIGINT) else 143


def _warn(text: str) -> None:
    err_console.print(text, soft_wrap=True, markup=False, highlight=False)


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
    from semx.training import checkpoints as ckpt
    from semx.training.runs import (RunFolder, VlmHealthWarning, check_disk_space, health_metadata, prepare_resume,
                           run_callbacks, save_vlm_state, vlm_stats)
    from semx.spec import load_spec
    from semx.training.trainer import StopNow, Trainer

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
        # a full or read-only disk is refused now, not at the first checkpoint
        check_disk_space(run.path, trainer, source, _warn)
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
        callbacks.append(VlmHealthWarning(_warn))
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
            try:
                result = trainer.run()
            except StopNow as stop:  # a second signal: stop at once
                code = _stop_at_once(run, run_spec, trainer, callbacks, stopper, stop)
                running = False
                raise typer.Exit(code) from None
            stopper.muted = True  # a signal now only waits for the last writes (milliseconds)
            save_vlm_state(run, trainer)
            status = "completed" if result.completed else "interrupted"
            extra: dict[str, Any] = {}
            if result.error:
                status, extra = "failed", {"error": "NonFiniteLoss", "message": result.error}
            run.write_metadata(run_spec, trainer, status=status, global_step=result.global_step,
                               phases_completed=result.phase_index, episodes=result.episodes,
                               vlm_stats=vlm_stats(trainer), **health_metadata(trainer), **extra)
            running = False
        finally:
            stopper.restore()
    except BaseException as err:
        if running:  # died mid-run (a bug, a full disk): say so, then re-raise
            try:
                save_vlm_state(run, trainer)
                run.write_metadata(run_spec, trainer, status="failed", error=type(err).__name__,
                                   message=str(err)[:500], global_step=trainer.global_step,
                                   vlm_stats=vlm_stats(trainer), **health_metadata(trainer))
            except Exception:  # noqa: BLE001 - the original error is the one to report
                pass
        raise
    finally:
        trainer.close()

    if result.error:
        kept = [p.name for p in ckpt.step_checkpoints(run.checkpoints)]
        print(f"error: training stopped at step {result.global_step}: {result.error.rsplit(' at step', 1)[0]}; "
              f"checkpoint {kept[-1] if kept else '(none)'} holds the last good state (before that update); "
              f"lower the learning rates or check the rewards before resuming", file=sys.stderr)
        raise typer.Exit(1)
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
