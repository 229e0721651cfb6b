"""A training session: ``train(spec) -> Run``, what ``semx train`` does, callable from a script.

A new run gets its folder (refused before anything is written when the name is taken or the
output folder cannot be one); a resumed run continues from its last good checkpoint. While the
curriculum runs, ``metadata.json`` says ``running``; it ends ``completed``, ``interrupted`` (a
signal, or a callback that stopped it) or ``failed`` (a non-finite loss, or a crash, with the
error), so that no run folder is left claiming to run. Nothing here prints: notes go to
``warn``, and the returned :class:`Run` says how the session ended.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Sequence

from semx.errors import SemxError, SpecError
from semx.scenes import rendering
from semx.training import checkpoints as ckpt
from semx.training.callbacks import CheckpointCallback, HealthWarning, StopOnSignal, run_callbacks
from semx.training.events import Callback, StopNow, TrainResult
from semx.training.health import health_metadata
from semx.training.run_folder import (RunFolder, check_disk_space, check_output_dir, default_run_name,
                                      estimate_checkpoint_bytes, vlm_stats)
from semx.training.state import prepare_resume, save_vlm_state

if TYPE_CHECKING:
    from semx.spec import RunSpec
    from semx.training.trainer import Trainer

#: a checkpoint up to this size is still written when a second signal stops the run at once
QUICK_CHECKPOINT_BYTES = 64 * 2**20

Warn = Callable[[str], None]


@dataclass
class StoppedAtOnce:
    """A second signal stopped the run wherever it was."""

    signum: int | None
    checkpoint: Path | None  # written (or already there) at the stop; None: see why_not
    why_not: str = ""


@dataclass
class Run:
    """A run folder and how this session of training it ended."""

    folder: RunFolder
    spec: RunSpec
    result: TrainResult | None = None  # None: every phase was already trained, or stopped at once
    resumed_from: Path | None = None  # the checkpoint this session continued from
    start_step: int = 0  # the global step this session started at
    signum: int | None = None  # the signal that asked the run to stop, if one did
    stopped_at_once: StoppedAtOnce | None = None
    global_step: int = 0

    @property
    def path(self) -> Path:
        return self.folder.path

    @property
    def already_complete(self) -> bool:
        return self.result is None and self.stopped_at_once is None

    def step_checkpoints(self) -> list[Path]:
        return ckpt.step_checkpoints(self.folder.checkpoints)


def train(
    spec: RunSpec | str | Path | None = None,
    *,
    resume: str | Path | None = None,
    name: str | None = None,
    output_dir: str | Path | None = None,
    overrides: Sequence[str] = (),
    callbacks: Iterable[Callback] = (),
    warn: Warn | None = None,
    handle_signals: bool = True,
) -> Run:
    """Train ``spec`` (a RunSpec, a YAML path, or ``None`` for the built-in quickstart) through
    its curriculum into a new run folder ``<output_dir>/<name>``, or continue the run folder
    ``resume`` (a folder, or a run name under ``output_dir``) from its last good checkpoint.

    ``callbacks`` run after the run folder's own (metrics, checkpoints); ``warn`` receives the
    one-line notes of a run (damaged checkpoints passed over, low disk space, VLM failures,
    where a resume continues from). With ``handle_signals`` the first SIGINT/SIGTERM stops the
    run after the current step and a second one at once (:class:`StopOnSignal`). Bad input
    raises a :class:`~semx.errors.SemxError` before any folder is written.
    """
    from semx.registry import Registry, spec_plugin_problems
    from semx.training import trainer as trainer_module

    if resume is not None and (spec is not None or overrides or name):
        raise SemxError("resume continues a run with its saved spec; give no spec, overrides or name")
    folder, spec_obj, source = _resolve(spec, resume, output_dir, overrides)
    registry = Registry()  # the one registry of this run: validation, then the env's plugins
    problems = spec_plugin_problems(spec_obj, registry, source=source)
    if problems:
        raise SpecError(problems)
    if folder is None:
        name = name or default_run_name(spec_obj.name, str(spec) if isinstance(spec, (str, Path)) else None)
        check_output_dir(*((output_dir, "--output-dir", "") if output_dir else (spec_obj.output_dir, source, "output_dir")))
        folder = RunFolder.new(spec_obj, name, output_dir)
    say = warn or _ignore
    with rendering.pinned(*renderer_pin(spec_obj, folder.path if resume is not None else None)):
        # builds the env: a bad scene or plugin fails here, before any folder is written
        trainer = trainer_module.Trainer(spec_obj, run_dir=str(folder.path), registry=registry)
        run = Run(folder, spec_obj)
        try:
            fallback = getattr(trainer.env, "renderer_fallback", None)
            if fallback:
                say(fallback)
            # a full or read-only disk is refused now, not at the first checkpoint
            check_disk_space(run.path, trainer, source, say)
            if resume is None:
                run.folder = RunFolder.create(spec_obj, str(name), output_dir, checked=True)
            return _session(run, trainer, resume is not None, list(callbacks), say, handle_signals)
        finally:
            trainer.close()


def renderer_pin(spec: RunSpec, run_dir: str | Path | None = None) -> tuple[str | None, str]:
    """``(renderer, reason)`` that ``auto`` must give for ``spec``'s envs (every env worker's,
    and a resumed run's), or ``(None, "")`` where the spec names its renderer itself.

    A run folder's ``metadata.json`` gives the renderer the run started with, and why; a new
    run takes what the rule picks on this machine now (:func:`semx.scenes.rendering.resolve_auto`)."""
    params = spec.scene.params if isinstance(spec.scene.params, dict) else {}
    wanted = params.get("renderer") or spec.env.renderer
    if wanted != "auto":
        return None, ""
    if run_dir is not None:
        try:
            meta = json.loads((Path(run_dir) / "metadata.json").read_text(encoding="utf-8"))
            recorded, why = meta.get("renderer"), str(meta.get("renderer_reason") or "")
        except (OSError, ValueError, AttributeError):
            recorded, why = None, ""
        if recorded in ("tiny", "egl"):
            return str(recorded), why or f"{recorded}: the run's renderer (metadata.json)"
    choice = rendering.resolve_auto(spec.env.width, spec.env.height)
    return choice.name, choice.reason


def _ignore(text: str) -> None:
    del text


def _resolve(spec: Any, resume: Any, output_dir: Any, overrides: Sequence[str]
             ) -> tuple[RunFolder | None, RunSpec, str]:
    """The run folder to resume (or None), the spec to train, and where it came from."""
    from semx.spec import RunSpec, apply_overrides, load_spec, quickstart_path, spec_from_mapping

    if resume is not None:
        folder = RunFolder.find(resume, output_dir or "runs")
        return folder, folder.load_spec(), str(folder.spec_path)
    if isinstance(spec, RunSpec):
        data = spec.model_dump(mode="json")
        if overrides:
            data = apply_overrides(data, overrides, "<overrides>")
        # validated as a spec to run, as a spec file is: combinations the trainer cannot run are refused
        return None, spec_from_mapping(data, run=True), "<spec>"
    path = Path(spec) if spec is not None else quickstart_path()
    return None, load_spec(path, overrides), str(path)


def _session(run: Run, trainer: Trainer, resuming: bool, extra: list[Callback], warn: Warn,
             handle_signals: bool) -> Run:
    """Resume if asked, run the curriculum, and keep ``metadata.json`` true whatever happens."""
    running = False  # metadata.json says "running": a crash must not leave it so
    try:
        if resuming:
            skipped: list[tuple[Path, str]] = []
            run.resumed_from = prepare_resume(run.folder, trainer, skipped)
            for _, reason in skipped:
                warn(f"warning: {reason}; using the previous checkpoint")
            if trainer.completed:
                run.global_step = trainer.global_step
                return run
        stopper = StopOnSignal()
        callbacks: list[Any] = run_callbacks(run.folder, run.spec, purge_step=trainer.global_step if resuming else None)
        trainer.callbacks = [*callbacks, *extra, HealthWarning(warn), stopper]
        run.folder.write_metadata(run.spec, trainer, status="running")
        running = True
        run.start_step = trainer.global_step
        if run.resumed_from is not None:
            warn(f"resuming {run.path} from {run.resumed_from.name}: phase {trainer.phase_index + 1}, step "
                 f"{trainer.phase_step} of the phase, {trainer.global_step} in all")
        if handle_signals:
            stopper.install()
        try:
            try:
                result = trainer.run()
            except StopNow as stop:  # a second signal: stop at once
                run.stopped_at_once = _stop_at_once(run, trainer, stopper, stop)
                running = False
                return run
            stopper.muted = True  # a signal now only waits for the last writes (milliseconds)
            _record_end(run, trainer, result)
            run.result, run.signum, running = result, stopper.signum, False
        finally:
            stopper.restore()
    except BaseException as err:
        if running:  # died mid-run (a bug, a full disk): say so, then re-raise
            _mark_failed(run, trainer, err)
        raise
    run.global_step = trainer.global_step
    return run


def _record_end(run: Run, trainer: Trainer, result: TrainResult) -> None:
    save_vlm_state(run.folder, trainer)
    status = "completed" if result.completed else "interrupted"
    extra: dict[str, Any] = {}
    if result.imitation_stopped is not None:
        extra = {"stopped": "during the imitation", "imitation_steps_done": result.imitation_stopped}
    if result.error:
        status, extra = "failed", {"error": "NonFiniteLoss", "message": result.error}
    run.folder.write_metadata(run.spec, trainer, status=status, global_step=result.global_step,
                              phases_completed=result.phase_index, episodes=result.episodes,
                              vlm_stats=vlm_stats(trainer), **health_metadata(trainer), **extra)


def _mark_failed(run: Run, trainer: Trainer, err: BaseException) -> None:
    try:
        save_vlm_state(run.folder, trainer)
        run.folder.write_metadata(run.spec, trainer, status="failed", error=type(err).__name__,
                                  message=str(err)[:500], global_step=trainer.global_step,
                                  vlm_stats=vlm_stats(trainer), **health_metadata(trainer))
    except Exception:  # noqa: BLE001 - the original error is the one to report
        pass


def _stop_at_once(run: Run, trainer: Trainer, stopper: StopOnSignal, stop: StopNow) -> StoppedAtOnce:
    """A second signal: write a checkpoint if one is consistent and quick, mark the run
    interrupted and keep the VLM counters."""
    saver = next(cb for cb in trainer.callbacks if isinstance(cb, CheckpointCallback))
    written, why_not = None, ""
    if saver.writing:
        why_not = "the signal came while a checkpoint was being written"
        saver.writing = False
    elif not trainer.between_steps:
        why_not = "the signal came in the middle of a step"
    elif saver.last_saved == trainer.global_step:
        written = ckpt.step_checkpoints(run.folder.checkpoints)[-1]
    elif estimate_checkpoint_bytes(trainer) > QUICK_CHECKPOINT_BYTES:
        why_not = f"a checkpoint of this run is about {estimate_checkpoint_bytes(trainer) / 2**20:.0f} MB"
    else:
        try:
            written = saver.save(trainer)
        except StopNow:
            why_not = "a further signal cut its checkpoint short"
    stopper.muted = True  # the last writes take milliseconds
    save_vlm_state(run.folder, trainer)
    run.folder.write_metadata(run.spec, trainer, status="interrupted", stopped="at once",
                              global_step=trainer.global_step, phases_completed=trainer.phase_index,
                              checkpoint=written.name if written else None, vlm_stats=vlm_stats(trainer),
                              **health_metadata(trainer))
    run.global_step = trainer.global_step
    return StoppedAtOnce(getattr(stop, "signum", None), written, why_not)
