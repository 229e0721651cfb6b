"""One trial of a grid, as a worker runs it: train a cell's spec for one seed, then evaluate it.

:func:`train_and_evaluate` is the same function under both executors (a local worker process
or a Ray task), so the same spec gives the same numbers under either. It trains with
:class:`semx.training.trainer.Trainer` into an ordinary run folder (:mod:`semx.training.run_folder`), evaluates the last
phase's checkpoint with :func:`semx.evaluation.evaluator.evaluate` on the spec's ``eval`` protocol, writes
the episode records into ``<run>/eval/`` and returns the trial's summary.

A trial whose folder already holds its run (an attempt that a stop, a crash or a dead worker cut
short) continues from that run's last good checkpoint, as ``semx train --resume`` does, and its
result says so (``resumed_from``, ``resumed_step``); a folder that cannot be continued (another
spec's run, no checkpoint, unreadable checkpoints) is cleared and the trial starts again, and its
result says why (``restarted``).
"""

from __future__ import annotations

import json
import shutil
import time
import traceback
from pathlib import Path
from typing import Any, Mapping, Sequence

from semx.errors import SemxError

#: the measures of Table 3, per trial (see :func:`summarize`)
SUMMARY_KEYS = ("max_pl", "tdo", "tdc")


def set_threads(threads: int) -> None:
    """This worker process's compute threads: torch's intra-op pool, and OpenCV's (ORB keypoints)."""
    import torch

    torch.set_num_threads(int(threads))
    try:
        import cv2

        cv2.setNumThreads(int(threads))
    except ImportError:  # pragma: no cover - opencv is a dependency
        pass


def summarize(records: Sequence[Any]) -> dict[str, Any]:
    """Table 3's measures of one trial's evaluation, in the Table-1 reading (``docs/metrics.md``).

    * ``max_pl``: the mean over scenes of each scene's largest PL, metres;
    * ``tdo``: the sum over scenes of each scene's per-episode mean TDO (``None`` when no
      detector ran in evaluation, the paper's '/');
    * ``tdc``: the same sum of detector calls made by the query action.

    The rest are extras for the JSON output: per-episode means of coverage, collisions, PL.
    """
    from semx.evaluation.measures import MEASURES
    from semx.evaluation.metrics import overall_summary

    s = overall_summary(records)
    tdc = MEASURES["tdc_total"].value(records)
    measured = any(r.detector_frames for r in records)
    return {
        "max_pl": float(s["max_pl"].mean),
        "tdo": float(s["tdo_total"]) if measured else None,
        "tdc": float(tdc),
        "tcs": float(s["tcs_total"]) if measured else None,
        "path_length_m": float(s["path_length_m"].mean),
        "coverage": float(s["coverage"].mean),
        "collisions": float(s["collisions"].mean),
        "scenes": int(s["scenes"]),
        "episodes": int(s["episodes"]),
    }


def table_records(records: Sequence[Any], phase: int) -> list[Any]:
    """The records Table 3 summarizes: the last phase's, acting greedy where the evaluation ran both
    ways (``eval.acting: both``; a sampled row is never averaged with the greedy one)."""
    last = [r for r in records if r.phase == phase]
    if not last:
        raise ValueError(f"no records of phase {phase} to summarize (the phases evaluated: "
                         f"{sorted({r.phase for r in records if r.phase is not None})})")
    greedy = [r for r in last if not r.sampled]
    return greedy or last


def continuation(run_dir: Path, spec_hash: str) -> str | None:
    """Why the run folder ``run_dir`` cannot be continued as the run of the spec with
    ``spec_hash``, or None when it can (it holds that spec's run and a checkpoint)."""
    try:
        saved = json.loads((run_dir / "metadata.json").read_text(encoding="utf-8")).get("spec_hash")
    except (OSError, ValueError, AttributeError):
        return "it holds no readable run (metadata.json)"
    if not (run_dir / "spec.yaml").is_file():
        return "it holds no run (spec.yaml)"
    if saved != spec_hash:
        return f"its run is of another spec ({saved}, not {spec_hash})"
    if not any((run_dir / "checkpoints").glob("*.pt")):
        return "it has no checkpoint"
    return None


def _open_run(spec: Any, run_dir: Path) -> tuple[Any, Any, dict[str, Any]]:
    """The trial's run folder and trainer: the run already in ``run_dir`` loaded from its last good
    checkpoint where it can be, else a new run (the folder cleared first); and what happened."""
    from semx.errors import CheckpointError
    from semx.scenes import rendering
    from semx.training import RunFolder, Trainer
    from semx.training.run_training import renderer_pin
    from semx.training.state import prepare_resume

    note: dict[str, Any] = {}
    if run_dir.exists():
        why = continuation(run_dir, spec.spec_hash())
        if why is None:
            run = RunFolder(run_dir)
            with rendering.pinned(*renderer_pin(spec, run_dir)):  # the renderer the run started with
                trainer = Trainer(spec, run_dir=str(run.path))
            try:
                found = prepare_resume(run, trainer)
            except CheckpointError as err:
                trainer.close()
                why = f"its checkpoints cannot be read ({err})"
            else:
                if found is not None:
                    return run, trainer, {"resumed_from": found.name, "resumed_step": trainer.global_step}
                return run, trainer, {"restarted": "it has no readable checkpoint; trained again in the folder"}
        note["restarted"] = f"{run_dir.name}: {why}; the trial started again"
        shutil.rmtree(run_dir)
    run = RunFolder.create(spec, run_dir.name, run_dir.parent)
    return run, Trainer(spec, run_dir=str(run.path)), note


def train_and_evaluate(spec_data: Mapping[str, Any], run_dir: str | Path, threads: int = 1) -> dict[str, Any]:
    """Train ``spec_data`` (a resolved spec as JSON data) into ``run_dir``, evaluate, summarize.

    ``run_dir`` holds no run yet, or one to continue (see the module's note). ``threads`` sets
    torch's and OpenCV's threads unless the spec's ``agent.torch_threads`` says otherwise. Step
    checkpoints (which hold the replay buffer) are deleted at the end; the phase checkpoints stay
    for ``semx eval``.
    """
    from semx.evaluation.evaluator import evaluate
    from semx.training import health_metadata, run_callbacks, vlm_stats
    from semx.spec import spec_from_mapping
    from semx.evaluation.tables import write_records

    set_threads(threads)
    spec = spec_from_mapping(dict(spec_data), source="<grid cell>")
    run_dir = Path(run_dir)
    t0, cpu0 = time.perf_counter(), time.process_time()
    run, trainer, note = _open_run(spec, run_dir)
    running = False
    try:
        trainer.callbacks = run_callbacks(run, spec, purge_step=trainer.global_step if "resumed_from" in note else None)
        run.write_metadata(spec, trainer, status="running")
        running = True
        result = trainer.run()
        run.write_metadata(spec, trainer, status="completed", global_step=result.global_step,
                           phases_completed=result.phase_index, episodes=result.episodes,
                           vlm_stats=vlm_stats(trainer), **health_metadata(trainer))
        running = False
    except BaseException as err:
        if running:
            try:
                run.write_metadata(spec, trainer, status="failed", error=type(err).__name__,
                                   global_step=trainer.global_step)
            except Exception:  # noqa: BLE001 - the original error is the one to report
                pass
        raise
    finally:
        trainer.close()
    t1 = time.perf_counter()
    for step_ckpt in run.checkpoints.glob("step-*.pt"):
        step_ckpt.unlink()
    phase = len(spec.curriculum)
    ev = evaluate(spec, run_dir=run.path, phases=list(range(1, phase + 1)) if spec.eval.phases == "all" else [phase])
    out = run.path / "eval"
    out.mkdir(parents=True, exist_ok=True)
    write_records(out / "episodes.jsonl", ev.records)
    (out / "protocol.json").write_text(json.dumps(ev.plan.to_json(), indent=2) + "\n", encoding="utf-8")
    return {
        "summary": summarize(table_records(ev.records, phase)),
        "phase": phase,
        "global_step": result.global_step,
        "train_episodes": result.episodes,
        "train_s": round(t1 - t0, 3),
        "eval_s": round(time.perf_counter() - t1, 3),
        "cpu_s": round(time.process_time() - cpu0, 3),  # of this process: below the wall time on a busy machine
        # set when the run's inputs were broken (metadata.json says degraded): the driver stores
        # the trial as degraded, outside Table 3 unless asked (docs/ablation.md)
        "degraded_reason": result.degraded_reason,
        **note,
    }


def failure(err: BaseException) -> dict[str, Any]:
    """A failed attempt as data: a one-line error, the traceback, and whether a retry may help
    (a :class:`SemxError` is the spec's or the data's fault and fails the same way again)."""
    message = str(err).strip().splitlines()[0] if str(err).strip() else ""
    return {
        "error": f"{type(err).__name__}: {message}" if message else type(err).__name__,
        "traceback": "".join(traceback.format_exception(type(err), err, err.__traceback__)),
        "retryable": not isinstance(err, SemxError),
    }
