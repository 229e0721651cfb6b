"""The Ray executor: each trial is a Ray task, on a local cluster or on an existing one.

Ray does the scheduling, the placement (``num_cpus``/``num_gpus`` per task are the resources per
trial) and the retries (``max_retries`` for a worker that died, ``retry_exceptions`` for one that
raised); the driver only submits the tasks and gathers their results with ``ray.wait``.

A task trains in a temporary folder on whichever node runs it and returns its run folder's
files (step checkpoints left out) with its result, so the driver needs no shared file system
with the cluster. A :class:`~semx.errors.SemxError` (a bad scene, a bad plugin param) is
returned as a failure instead of raised, so Ray does not retry what would fail the same way.

``ray`` is imported only here, and only when this executor runs.
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

from semx.ablation.jobs import FinishFn, Job, StartFn, TrialFn
from semx.ablation.store import pack_run
from semx.ablation.trial import failure, train_and_evaluate
from semx.errors import SemxError

INSTALL_HINT = "pip install 'ray>=2.9'  (or: pip install 'semx[test]')"


def import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise SemxError(f"--executor ray needs Ray, which is not installed: {INSTALL_HINT}") from None
    return ray


def reaches(reach: tuple[str, str] | None) -> bool:
    """Whether this process sees the driver's grid folder: it reads the driver's token there."""
    if reach is None:
        return False
    try:
        return Path(reach[0]).read_text(encoding="utf-8") == reach[1]
    except OSError:
        return False


def ray_trial(fn: TrialFn, spec_data: Mapping[str, Any], key: str, threads: int,
              shared_dir: str | None = None, reach: tuple[str, str] | None = None) -> dict[str, Any]:
    """The body of a Ray task: one trial. Where the worker sees the driver's folder
    (:func:`reaches`), in the trial's own run folder ``shared_dir``, so a trial cut short
    continues from its checkpoint; elsewhere in a temporary folder, its files shipped back."""
    if shared_dir is not None and reaches(reach):
        try:
            result = fn(spec_data, Path(shared_dir), threads)
        except SemxError as err:  # deterministic: report it, do not let Ray retry it
            return {"ok": False, **failure(err), "shared": True}
        return {"ok": True, "result": result, "shared": True}
    tmp = tempfile.mkdtemp(prefix="semx-trial-")
    run_dir = Path(tmp) / key
    try:
        try:
            result = fn(spec_data, run_dir, threads)
        except SemxError as err:  # deterministic: report it, do not let Ray retry it
            files = pack_run(run_dir) if run_dir.exists() else {}
            return {"ok": False, **failure(err), "files": files}
        return {"ok": True, "result": result, "files": pack_run(run_dir)}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _ray_failure(ray: Any, err: BaseException) -> dict[str, Any]:
    """A task that failed after Ray's retries, as an outcome."""
    exc = ray.exceptions
    if isinstance(err, exc.RayTaskError):
        cause = getattr(err, "cause", None)
        if isinstance(cause, BaseException):
            out = failure(cause)
            out["traceback"] = str(err)
            return out
    if isinstance(err, (exc.WorkerCrashedError, exc.NodeDiedError, exc.LocalRayletDiedError)):
        return {"ok": False, "error": f"Ray worker died: {type(err).__name__}", "traceback": str(err),
                "retryable": True}
    if isinstance(err, exc.TaskCancelledError):
        return {"ok": False, "error": "Ray task cancelled", "traceback": str(err), "retryable": True}
    return failure(err)


def run_ray(
    jobs: Sequence[Job],
    *,
    workers: int | None = None,
    threads: int = 1,
    gpus_per_trial: float = 0.0,
    address: str | None = None,
    max_failures: int = 1,
    on_start: StartFn,
    on_finish: FinishFn,
    trial_fn: TrialFn | None = None,
    poll_s: float = 0.5,
    reach: tuple[str, str] | None = None,
) -> dict[str, Any]:
    """Run ``jobs`` as Ray tasks and report each start and end through the callbacks.

    ``reach`` (:meth:`GridStore.reach_probe`) lets a task that sees the driver's folder run its
    trial there (:func:`ray_trial`).

    ``address`` None starts a local cluster for this run (``workers × threads`` CPUs, default all
    of this machine's) and shuts it down at the end; otherwise ``ray.init(address=...)`` joins
    an existing cluster (``auto``: the one running on this machine; ``ray://host:10001``: Ray
    Client). When Ray is already initialised in this process it is used as it is. ``workers``
    caps the trials in flight; ``None`` lets the cluster's resources decide. Returns facts about
    the cluster (for the record).
    """
    ray = import_ray()
    fn = trial_fn or train_and_evaluate
    started = _init_ray(ray, address, workers, threads)
    try:
        cluster_cpus = float(ray.cluster_resources().get("CPU", 1.0))
        capacity = max(1, int(cluster_cpus // max(1, threads)))
        if workers:
            capacity = min(capacity, workers)
        task = ray.remote(ray_trial).options(
            num_cpus=threads, num_gpus=gpus_per_trial, max_retries=max_failures, retry_exceptions=True,
            name="semx-trial",
        )
        _drive(ray, task, fn, jobs, workers=workers, capacity=capacity, threads=threads, max_failures=max_failures,
               on_start=on_start, on_finish=on_finish, poll_s=poll_s, reach=reach)
        return {"cluster_cpus": cluster_cpus, "capacity": capacity, "started_cluster": started}
    finally:
        if started:
            ray.shutdown()


def _init_ray(ray: Any, address: str | None, workers: int | None, threads: int) -> bool:
    """Join ``address``, or start a local cluster, unless Ray is already up; True when this run started one."""
    if ray.is_initialized():
        return False
    kwargs: dict[str, Any] = dict(include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING)
    if address:
        ray.init(address=address, **kwargs)
        return False
    cpus = (workers or os.cpu_count() or 1) * max(1, threads)
    ray.init(address="local", num_cpus=cpus, **kwargs)
    return True


def _drive(ray: Any, task: Any, fn: TrialFn, jobs: Sequence[Job], *, workers: int | None, capacity: int,
           threads: int, max_failures: int, on_start: StartFn, on_finish: FinishFn, poll_s: float,
           reach: tuple[str, str] | None = None) -> None:
    """Submit ``jobs`` (at most ``capacity`` in flight when ``workers`` is set), report starts and
    ends as they happen, and cancel what is still in flight when interrupted."""
    pending = list(jobs)
    inflight: dict[Any, tuple[Job, float]] = {}  # object ref -> (job, submit time)
    order: list[Any] = []  # refs in submission order; the first `capacity` are running
    started_keys: set[str] = set()

    def start_once(job: Job) -> None:
        if job.key not in started_keys:
            started_keys.add(job.key)
            on_start(job)

    try:
        while pending or inflight:
            while pending and (not workers or len(inflight) < capacity):
                job = pending.pop(0)
                ref = task.remote(fn, job.spec_data, job.key, threads, str(job.run_dir.resolve()), reach)
                inflight[ref] = (job, time.perf_counter())
                order.append(ref)
            # Ray does not tell the driver when a task starts; with FIFO scheduling on a
            # cluster of `capacity` slots, the oldest `capacity` tasks in flight are running
            for ref in order[:capacity]:
                start_once(inflight[ref][0])
            ready, _ = ray.wait(order, num_returns=1, timeout=poll_s)
            for ref in ready:
                job, t0 = inflight.pop(ref)
                order.remove(ref)
                msg = _outcome(ray, ref, max_failures)
                msg["wall_s"] = round(time.perf_counter() - t0, 3)
                start_once(job)
                on_finish(job, msg)
    finally:
        for ref in list(inflight):  # interrupted: cancel what is still queued or running
            try:
                ray.cancel(ref, force=True)
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass


def _outcome(ray: Any, ref: Any, max_failures: int) -> dict[str, Any]:
    """A finished task's message; a task that raised becomes a failed outcome with its attempts."""
    msg: dict[str, Any]
    try:
        msg = ray.get(ref)
    except Exception as err:  # noqa: BLE001 - every failure becomes an outcome
        msg = {"ok": False, **_ray_failure(ray, err)}
        msg["attempts"] = max_failures + 1 if msg.get("retryable") else 1
    else:
        msg.setdefault("attempts", 1)
    return msg
