"""One trial of a grid, as a worker runs it: train a cell's spec for one seed, then evaluate it.

:func:`train_and_evaluate` is the same function under both executors (a local worker process
or a Ray task), so the same spec gives the same numbers under either. It trains with
:class:`semx.training.trainer.Trainer` into an ordinary run folder (:mod:`semx.training.run_folder`), evaluates the last
phase's checkpoint with :func:`semx.evaluation.evaluator.evaluate` on the spec's ``eval`` protocol, writes
the episode records into ``<run>/eval/`` and returns the trial's summary.
"""

from __future__ import annotations

import json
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


def train_and_evaluate(spec_data: Mapping[str, Any], run_dir: str | Path, threads: int = 1) -> dict[str, Any]:
    """Train ``spec_data`` (a resolved spec as JSON data) into ``run_dir``, evaluate, summarize.

    ``run_dir`` must not hold a run yet. ``threads`` sets torch's and OpenCV's threads unless the
    spec's ``agent.torch_threads`` says otherwise. Step checkpoints (which hold the replay
    buffer) are deleted at the end; the phase checkpoints stay for ``semx eval``.
    """
    from semx.evaluation.evaluator import evaluate
    from semx.training import RunFolder, Trainer, health_metadata, run_callbacks, vlm_stats
    from semx.spec import spec_from_mapping
    from semx.evaluation.tables import write_records

    set_threads(threads)
    spec = spec_from_mapping(dict(spec_data), source="<grid cell>")
    run_dir = Path(run_dir)
    t0, cpu0 = time.perf_counter(), time.process_time()
    run = RunFolder.create(spec, run_dir.name, run_dir.parent)
    trainer = Trainer(spec, run_dir=str(run.path))
    running = False
    try:
        trainer.callbacks = run_callbacks(run, spec)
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
    ev = evaluate(spec, run_dir=run.path, phases=[phase])
    out = run.path / "eval"
    out.mkdir(parents=True, exist_ok=True)
    write_records(out / "episodes.jsonl", ev.records)
    (out / "protocol.json").write_text(json.dumps(ev.plan.to_json(), indent=2) + "\n", encoding="utf-8")
    return {
        "summary": summarize(ev.records),
        "phase": phase,
        "global_step": result.global_step,
        "train_episodes": result.episodes,
        "train_s": round(t1 - t0, 3),
        "eval_s": round(time.perf_counter() - t1, 3),
        "cpu_s": round(time.process_time() - cpu0, 3),  # of this process: below the wall time on a busy machine
        # set when the run's inputs were broken (metadata.json says degraded): the driver stores
        # the trial as degraded, outside Table 3 unless asked (docs/ablation.md)
        "degraded_reason": result.degraded_reason,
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
