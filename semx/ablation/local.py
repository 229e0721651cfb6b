"""The local executor: a pool of ``workers`` worker processes on this machine.

Each worker is a ``spawn``-ed process that imports torch once and then runs trial after trial
(a :class:`~semx.training.trainer.Trainer` puts torch's threads and generators back when it closes, so
trials do not leak into each other, as in a Ray worker). A worker that dies mid-trial
(``kill -9``, the OOM killer, a segfault) ends only that trial: the pool sees the process gone
without a result, records the attempt as failed with how it died, starts a fresh worker and goes
on with the other trials.

A failed attempt is retried up to ``max_failures`` more times, except when it failed with a
:class:`~semx.errors.SemxError` (a bad scene, a bad plugin param): that fails the same way again.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import time
from collections import deque
from dataclasses import dataclass
from multiprocessing.connection import wait
from pathlib import Path
from typing import Any, Callable, Sequence

from semx.ablation.jobs import FinishFn, Job, StartFn, TrialFn, describe_exit
from semx.ablation.trial import failure, train_and_evaluate


def _worker(conn: Any, fn: TrialFn, threads: int) -> None:
    """A worker process: run the trials the pool sends, answer each with its result or failure."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to handle
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        spec_data, run_dir = task
        try:
            msg: dict[str, Any] = {"ok": True, "result": fn(spec_data, Path(run_dir), threads)}
        except BaseException as err:  # noqa: BLE001 - everything is reported to the driver
            msg = {"ok": False, **failure(err)}
        conn.send(msg)


@dataclass
class _Slot:
    proc: Any
    conn: Any
    job: Job | None = None


def run_local(  # noqa: C901 - the process pool's one event loop: start, wait, collect, time out, cancel
    jobs: Sequence[Job],
    *,
    workers: int,
    threads: int = 1,
    max_failures: int = 1,
    on_start: StartFn,
    on_finish: FinishFn,
    prepare: Callable[[Job], Any] | None = None,
    trial_fn: TrialFn | None = None,
    poll_s: float = 0.5,
) -> None:
    """Run ``jobs`` on ``workers`` processes; report each start and end through the callbacks.

    ``prepare(job)`` empties the job's run folder before each attempt. ``trial_fn`` replaces
    :func:`~semx.ablation.trial.train_and_evaluate` (the workers must be able to import it).
    """
    fn = trial_fn or train_and_evaluate
    ctx = mp.get_context("spawn")
    queue: deque[Job] = deque(jobs)
    attempts: dict[str, int] = {}
    first_start: dict[str, float] = {}
    slots: list[_Slot] = []

    def spawn() -> _Slot:
        mine, theirs = ctx.Pipe(duplex=True)
        proc = ctx.Process(target=_worker, args=(theirs, fn, threads), name="semx-ablate-worker", daemon=True)
        proc.start()
        theirs.close()
        return _Slot(proc, mine)

    def finish(slot: _Slot, msg: dict[str, Any]) -> None:
        job = slot.job
        assert job is not None
        slot.job = None
        if not msg["ok"] and msg.get("retryable") and attempts[job.key] <= max_failures:
            queue.appendleft(job)  # another try, before the trials not yet started
            return
        msg["attempts"] = attempts[job.key]
        msg["wall_s"] = round(time.perf_counter() - first_start[job.key], 3)
        on_finish(job, msg)

    try:
        slots = [spawn() for _ in range(max(1, min(workers, len(queue))))]
        while queue or any(s.job is not None for s in slots):
            for i, slot in enumerate(slots):
                if slot.job is None and queue:
                    if not slot.proc.is_alive():  # an idle worker that died: replace it
                        slot.conn.close()
                        slot = slots[i] = spawn()
                    job = queue.popleft()
                    attempts[job.key] = attempts.get(job.key, 0) + 1
                    if prepare is not None:
                        prepare(job)
                    slot.job = job
                    slot.conn.send((job.spec_data, str(job.run_dir)))
                    if job.key not in first_start:
                        first_start[job.key] = time.perf_counter()
                        on_start(job)
            busy = [s for s in slots if s.job is not None]
            ready = set(wait([s.conn for s in busy] + [s.proc.sentinel for s in busy], timeout=poll_s))
            for slot in slots:
                if slot.job is None or not ({slot.conn, slot.proc.sentinel} & ready):
                    continue
                msg = None
                try:
                    if slot.conn.poll():
                        msg = slot.conn.recv()
                except (EOFError, OSError):
                    msg = None
                if msg is not None:
                    finish(slot, msg)
                    continue
                if slot.proc.is_alive():
                    continue  # its end of the pipe closed a moment before the process ends
                slot.proc.join()
                died = describe_exit(slot.proc.exitcode)
                slot.conn.close()  # the slot gets a fresh worker when it is given a trial again
                finish(slot, {"ok": False, "error": f"worker process died ({died})", "traceback": "",
                              "retryable": True})
    finally:
        for slot in slots:
            try:
                if slot.job is None and slot.proc.is_alive():
                    slot.conn.send(None)  # done: let it exit on its own
            except (OSError, ValueError):
                pass
        deadline = time.perf_counter() + 5.0
        for slot in slots:
            if slot.job is not None:  # interrupted mid-trial: stop it now
                slot.proc.terminate()
            slot.proc.join(max(0.1, deadline - time.perf_counter()))
            if slot.proc.is_alive():
                slot.proc.kill()
                slot.proc.join()
            slot.conn.close()
