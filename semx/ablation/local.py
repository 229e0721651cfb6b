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
from semx.envpool import start_ignoring_sigint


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


def run_local(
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
    pool = _Pool(jobs, fn=trial_fn or train_and_evaluate, threads=threads, max_failures=max_failures,
                 on_start=on_start, on_finish=on_finish, prepare=prepare)
    try:
        pool.slots = [pool.spawn() for _ in range(max(1, min(workers, len(pool.queue))))]
        while pool.queue or any(s.job is not None for s in pool.slots):
            pool.hand_out()
            pool.collect(poll_s)
    finally:
        pool.close()


class _Pool:
    """The process pool's state and its one event loop's steps: hand out, collect, close."""

    def __init__(self, jobs: Sequence[Job], *, fn: TrialFn, threads: int, max_failures: int,
                 on_start: StartFn, on_finish: FinishFn, prepare: Callable[[Job], Any] | None):
        self.fn, self.threads, self.max_failures = fn, threads, max_failures
        self.on_start, self.on_finish, self.prepare = on_start, on_finish, prepare
        self.ctx = mp.get_context("spawn")
        self.queue: deque[Job] = deque(jobs)
        self.attempts: dict[str, int] = {}
        self.first_start: dict[str, float] = {}
        self.slots: list[_Slot] = []

    def spawn(self) -> _Slot:
        mine, theirs = self.ctx.Pipe(duplex=True)
        proc = self.ctx.Process(target=_worker, args=(theirs, self.fn, self.threads), name="semx-ablate-worker",
                                daemon=True)
        start_ignoring_sigint(proc)
        theirs.close()
        return _Slot(proc, mine)

    def hand_out(self) -> None:
        """Give each idle slot the next queued trial (a fresh worker where the idle one died)."""
        for i, slot in enumerate(self.slots):
            if slot.job is None and self.queue:
                if not slot.proc.is_alive():  # an idle worker that died: replace it
                    slot.conn.close()
                    slot = self.slots[i] = self.spawn()
                job = self.queue.popleft()
                self.attempts[job.key] = self.attempts.get(job.key, 0) + 1
                if self.prepare is not None:
                    self.prepare(job)
                slot.job = job
                slot.conn.send((job.spec_data, str(job.run_dir)))
                if job.key not in self.first_start:
                    self.first_start[job.key] = time.perf_counter()
                    self.on_start(job)

    def collect(self, poll_s: float) -> None:
        """Wait up to ``poll_s`` for a busy slot to answer or its worker to die, and finish those trials."""
        busy = [s for s in self.slots if s.job is not None]
        ready = set(wait([s.conn for s in busy] + [s.proc.sentinel for s in busy], timeout=poll_s))
        for slot in self.slots:
            if slot.job is None or not ({slot.conn, slot.proc.sentinel} & ready):
                continue
            msg = None
            try:
                if slot.conn.poll():
                    msg = slot.conn.recv()
            except (EOFError, OSError):
                msg = None
            if msg is not None:
                self.finish(slot, msg)
                continue
            if slot.proc.is_alive():
                continue  # its end of the pipe closed a moment before the process ends
            slot.proc.join()
            died = describe_exit(slot.proc.exitcode)
            slot.conn.close()  # the slot gets a fresh worker when it is given a trial again
            self.finish(slot, {"ok": False, "error": f"worker process died ({died})", "traceback": "",
                               "retryable": True})

    def finish(self, slot: _Slot, msg: dict[str, Any]) -> None:
        job = slot.job
        assert job is not None
        slot.job = None
        if not msg["ok"] and msg.get("retryable") and self.attempts[job.key] <= self.max_failures:
            self.queue.appendleft(job)  # another try, before the trials not yet started
            return
        msg["attempts"] = self.attempts[job.key]
        msg["wall_s"] = round(time.perf_counter() - self.first_start[job.key], 3)
        self.on_finish(job, msg)

    def close(self) -> None:
        """Let idle workers exit, stop the ones mid-trial (interrupted), and reap them all."""
        for slot in self.slots:
            try:
                if slot.job is None and slot.proc.is_alive():
                    slot.conn.send(None)  # done: let it exit on its own
            except (OSError, ValueError):
                pass
        deadline = time.perf_counter() + 5.0
        for slot in self.slots:
            if slot.job is not None:  # interrupted mid-trial: stop it now
                slot.proc.terminate()
            slot.proc.join(max(0.1, deadline - time.perf_counter()))
            if slot.proc.is_alive():
                slot.proc.kill()
                slot.proc.join()
            slot.conn.close()
