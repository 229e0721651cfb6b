"""The closing summary's episodes, run on a spare core while the run still trains.

``semx train`` of the built-in quickstart ends with a summary: every phase and the baselines on
the spec's ``eval`` scenes (:func:`~semx.evaluation.evaluator.summary_tables`). The training loop
acts and learns on one core, so on a machine with two or more a core waits idle while it runs.
:class:`EvalAhead` is a training callback that uses it:

* when training starts it starts one evaluation worker (:class:`~semx.evaluation.parallel.Workers`,
  the same worker process ``--workers`` starts, at a lower priority: :data:`NICE`) and queues
  the baselines' episodes;
* when phase ``k`` ends, its checkpoint is written, and it queues phase ``k``'s episodes (the
  last phase's are left to the summary, which starts as soon as training ends);
* :meth:`EvalAhead.result` stops after the episode in flight and returns what ran, which the
  summary passes on as ``known``: it runs only the episodes still missing.

**Same records.** The worker builds its env from the run's spec and plays each episode from the
plan's start pose, as any evaluation worker does, so a row run ahead equals the row the summary
would have run, the timing fields apart (``wall_s``, ``steps_per_s``); the summary's files and
tables do not depend on which episodes ran ahead. Anything that goes wrong ahead (a worker that
fails or dies) only stops the work ahead; the summary then runs those episodes itself, and
raises any error they really have there.
"""

from __future__ import annotations

import collections
import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from semx.envpool import usable_cpus
from semx.training.events import Callback

#: the worker ahead runs at this lower priority, so that it takes only what training leaves idle
NICE = 10

if TYPE_CHECKING:
    from semx.evaluation.episodes import EvalPlan
    from semx.evaluation.outputs import EvalResult
    from semx.evaluation.parallel import EpisodeJob, PolicyJob, Workers
    from semx.training.trainer import Trainer


@dataclass
class AheadStats:
    """What ran ahead: episodes finished and queued, and why the work ahead stopped early (if it did)."""

    done: int = 0
    queued: int = 0
    error: str | None = None
    labels: list[str] = field(default_factory=list)


class EvalAhead(Callback):
    """Run a run's summary episodes (``episodes`` start poses per scene, the spec's baselines and
    each finished phase but the last) on one worker process while the run trains.

    Off (it does nothing) with fewer than ``min_cpus`` usable cores, for a trainer without a run
    folder, and for a run whose env cannot plan its evaluation (a plain gymnasium env)."""

    def __init__(self, episodes: int = 1, min_cpus: int = 2):
        self.episodes = int(episodes)
        self.min_cpus = int(min_cpus)
        self.plan: EvalPlan | None = None
        self.stats = AheadStats()
        self._spec: Any = None
        self._pool: Workers | None = None
        self._queue: collections.deque[EpisodeJob] = collections.deque()
        self._records: list[Any] = []
        self._maps: dict[str, Any] = {}
        self._mapped: set[str] = set()
        self._cv = threading.Condition()
        self._stopping = False
        self._thread: threading.Thread | None = None

    # -- the training hooks ------------------------------------------------------------------

    def on_train_start(self, trainer: Trainer) -> None:
        if self._thread is not None or usable_cpus() < self.min_cpus or trainer.run_dir is None:
            return
        from semx.evaluation.evaluator import plan_from, policy_jobs
        from semx.evaluation.parallel import Workers

        spec = trainer.spec
        try:
            self.plan = plan_from(spec, trainer.env, None, self.episodes)
        except Exception:  # noqa: BLE001 - no scene set to plan on: the summary evaluates it all
            return
        self._spec = spec
        self._pool = Workers(spec, str(trainer.run_dir), self.plan, 1, nice=NICE)
        self._thread = threading.Thread(target=self._loop, name="semx-eval-ahead", daemon=True)
        self._thread.start()
        self._submit(policy_jobs(spec, [], spec.eval.baselines))

    def on_phase_end(self, trainer: Trainer, phase_index: int) -> None:
        if self._thread is None or phase_index + 1 >= len(trainer.spec.curriculum):
            return  # the last phase: training ends now, and the summary's workers take it
        from semx.evaluation.evaluator import policy_jobs

        self._submit(policy_jobs(self._spec, [phase_index + 1], []))

    # -- the summary's side ------------------------------------------------------------------

    def result(self) -> EvalResult | None:
        """Stop after the episode in flight; the episodes that ran (None if nothing ran ahead)."""
        from semx.evaluation.outputs import EvalResult

        self.close()
        if self.plan is None or not self._records:
            return None
        return EvalResult(self.plan, list(self._records), dict(self._maps))

    def close(self) -> None:
        """Stop the work ahead and its worker (idempotent)."""
        with self._cv:
            self._stopping = True
            self._queue.clear()
            self._cv.notify_all()
        if self._thread is not None:
            self._thread.join()
        if self._pool is not None:
            self._pool.close(abort=self.stats.error is not None)
            self._pool = None

    # -- the worker thread -------------------------------------------------------------------

    def _submit(self, policies: list[PolicyJob]) -> None:
        from semx.evaluation.parallel import episode_jobs

        assert self.plan is not None
        jobs = episode_jobs(policies, self.plan)
        with self._cv:
            if self._stopping:
                return
            self._queue.extend(jobs)
            self.stats.queued += len(jobs)
            self.stats.labels.extend(p.label for p in policies)
            self._cv.notify_all()

    def _next(self) -> EpisodeJob | None:
        import dataclasses

        with self._cv:
            while not self._queue and not self._stopping:
                self._cv.wait()
            if self._stopping:
                return None
            job = self._queue.popleft()
        if job.scene_id not in self._mapped:  # the scene's top-down map comes with its first episode
            self._mapped.add(job.scene_id)
            job = dataclasses.replace(job, want_map=True)
        return job

    def _loop(self) -> None:
        pool = self._pool
        assert pool is not None
        while (job := self._next()) is not None:
            try:
                pool.send(0, job)
                pool.ready([0])
                record, top = pool.receive(0, job)
            except BaseException as err:  # noqa: BLE001 - the summary runs the rest itself
                self.stats.error = f"{type(err).__name__}: {err}"
                with self._cv:
                    self._stopping = True
                return
            self._records.append(record)
            if top is not None:
                self._maps.setdefault(job.scene_id, top)
            self.stats.done += 1
