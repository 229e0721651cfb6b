"""Evaluation episodes on worker processes, with the records of the in-process loop.

Each job is one episode: a policy label × scene × episode, from the plan's start pose
``plan.episode_seed(scene, episode)``. :func:`run_parallel` starts ``n`` worker processes
(``spawn``), each of which builds its own env from the run's spec, its own measuring detector,
and loads the phase agents it is sent jobs for from ``<run>/checkpoints`` (CPU torch, one
thread). A worker runs whole episodes with :func:`~semx.evaluation.episodes.run_episode` and
sends back the :class:`~semx.evaluation.metrics.EpisodeRecord` (and a scene's top-down map the
first time the parent asks for it). The parent puts the records back in the in-process order
(policy, then scene, then episode), so tables and files do not depend on which worker ran what.

**Same records.** Every episode starts from ``env.reset(seed=plan.episode_seed(scene, episode))``
and every policy, detector and VLM backend is reset from that seed, so an episode does not
depend on what its env ran before: the records equal the in-process ones apart from the timing
fields (``wall_s``, ``steps_per_s``), for plugins that are deterministic given their seeds.

**Order of work.** Jobs go out scene by scene, and a free worker takes the next job of the scene
it has loaded while there is one, so a scene is built about once per worker that visits it.

**Failures and Ctrl-C.** A worker that raises sends its error, and the parent raises it (a
:class:`~semx.errors.SemxError` as it is; anything else, or a worker that dies, as a
:class:`WorkerError` naming the episode) after stopping every worker. Workers ignore SIGINT:
a Ctrl-C at the terminal reaches the parent, which terminates them. Nothing is written until
every episode is back, so an interrupted evaluation leaves earlier outputs as they were.
"""

from __future__ import annotations

import collections
import dataclasses
import multiprocessing as mp
import os
import signal
import sys
import traceback
from dataclasses import dataclass, field
from multiprocessing.connection import wait
from pathlib import Path
from typing import Any, Container, Mapping, Sequence

from semx.env import unwrap_env
from semx.envpool import _portable, reap, start_ignoring_sigint, usable_cpus, worker_stopped
from semx.errors import SemxError
from semx.evaluation.episodes import (
    agent_policy,
    EvalPlan,
    EvalProgress,
    measuring_detector,
    ProgressFn,
    build_baseline,
    load_phase_agent,
    record_context,
    run_episode,
)
from semx.evaluation.metrics import EpisodeRecord
from semx.evaluation.videos import VideoRequest, stem_for
from semx.protocols import TopDownMap
from semx.spec import RunSpec

#: at most this many workers, as for ``train.env_workers``
MAX_WORKERS = 64
#: ``auto`` runs in this process below this many env steps in all (policies × scenes × episodes
#: × steps): starting a worker (torch, pybullet, the env and its scene) costs a few seconds, which
#: a smaller evaluation does not win back on two cores (docs/defaults.md)
AUTO_MIN_STEPS = 2000
#: ``auto`` uses at most this many workers (one per core)
AUTO_MAX_WORKERS = 16


class WorkerError(SemxError):
    """An evaluation worker failed other than by a user's mistake: it raised an unexpected
    exception or stopped. The CLI prints its one line and exits 1 (not 2: not bad input)."""

    exit_code = 1

    def __init__(self, message: str, worker_traceback: str = ""):
        super().__init__(message)
        #: the worker's traceback, when it raised
        self.worker_traceback = worker_traceback


@dataclass(frozen=True)
class PolicyJob:
    """What is evaluated under one label: a phase checkpoint or a baseline, with its weights."""

    label: str
    phase: int | None
    baseline: str | None  # the baseline plugin's name
    weights: Mapping[str, float]
    params: Mapping[str, Any] = field(default_factory=dict)  # the baseline's params
    sampled: bool = False  # a phase acting with its exploration noise (eval.acting), not greedily


@dataclass(frozen=True)
class EpisodeJob:
    """One episode to run; ``index`` is its place in the in-process order."""

    index: int
    policy: PolicyJob
    scene_index: int
    scene_id: str
    episode: int
    want_map: bool = False
    video: str | None = None  # the stem of its video, when it is filmed
    video_fps: float = 5.0


# ---------------------------------------------------------------------------------------------
# How many workers
# ---------------------------------------------------------------------------------------------


def parse_workers(value: Any, option: str = "--workers") -> int | str:
    """``auto`` or a whole number 0..:data:`MAX_WORKERS` (text as typed, or a number); anything
    else is a :class:`SemxError` ``--workers: ...``."""
    text = str(value).strip().lower() if isinstance(value, str) else value
    if text == "auto":
        return "auto"
    if isinstance(text, str) and text.isdigit():
        text = int(text)
    if isinstance(text, int) and not isinstance(text, bool) and 0 <= text <= MAX_WORKERS:
        return text
    raise SemxError(f"{option}: must be a whole number from 0 to {MAX_WORKERS} or 'auto', not {value!r}")


def resolve_eval_workers(value: Any, episodes: int, env_steps: int, cpus: int | None = None) -> int:
    """The worker count for an evaluation of ``episodes`` episodes, ``env_steps`` steps in all
    (0: in this process). ``auto`` is one worker per core (at most :data:`AUTO_MAX_WORKERS`), or 0
    with one core, under :data:`AUTO_MIN_STEPS` steps, or in a worker process (:func:`_in_a_worker`);
    a number is never more than the episodes. A daemonic process (which may not start processes)
    always runs in-process."""
    n = parse_workers(value)
    if mp.current_process().daemon:
        return 0
    if n == "auto":
        cores = usable_cpus() if cpus is None else int(cpus)
        if cores < 2 or env_steps < AUTO_MIN_STEPS or _in_a_worker():
            return 0
        n = min(cores, AUTO_MAX_WORKERS)
    return max(0, min(int(n), episodes))


def _in_a_worker() -> bool:
    """Whether this process is itself a worker (a multiprocessing child such as an ablation trial,
    or a Ray task): whoever started it already spreads the work over the cores."""
    if mp.parent_process() is not None:
        return True
    ray = sys.modules.get("ray")
    try:
        return bool(ray is not None and ray.is_initialized())
    except Exception:  # noqa: BLE001 - a partial or stand-in ray module
        return False


# ---------------------------------------------------------------------------------------------
# The worker
# ---------------------------------------------------------------------------------------------


def _cv_threads(n: int) -> None:
    """OpenCV's threads (ORB keypoints): one per worker, as the workers share the cores."""
    try:
        import cv2

        cv2.setNumThreads(n)
    except ImportError:  # pragma: no cover - opencv is a dependency
        pass


class _Runner:
    """One worker's env, measuring detector and policies, built once and kept for every job."""

    def __init__(self, spec: RunSpec, run_dir: str | None, plan: EvalPlan, index: int, count: int):
        from semx.composition import run_detects_always
        from semx.env import make_env

        _cv_threads(1)
        self.spec, self.run_dir, self.plan = spec, run_dir, plan
        # env_index/env_count as the trainer's workers: each backend keeps to its share of a VLM budget;
        # the same env and observation wrappers as the evaluator's own (make_env)
        self.env = make_env(spec, run_dir, env_index=index, env_count=count, detect_always=run_detects_always(spec))
        self.measure = measuring_detector(self.env, spec, plan)
        self.policies: dict[str, Any] = {}
        self.label: str | None = None

    def policy(self, job: PolicyJob) -> Any:
        if job.label not in self.policies:
            if job.phase is not None:
                import torch

                torch.set_num_threads(1)
                if self.run_dir is None:
                    raise SemxError("evaluating the agent needs a run folder with phase checkpoints")
                agent = load_phase_agent(self.run_dir, job.phase, self.env, self.spec)
                self.policies[job.label] = agent_policy(agent, job.phase, self.spec, sampled=job.sampled)
            else:
                self.policies[job.label] = build_baseline(self.spec, self.env, job)
        return self.policies[job.label]

    def run(self, job: EpisodeJob) -> tuple[EpisodeRecord, TopDownMap]:
        policy = self.policy(job.policy)
        if job.policy.label != self.label:  # as the in-process loop does before each label's episodes
            unwrap_env(self.env).set_phase(dict(job.policy.weights), scenes=self.plan.scenes,
                                           max_steps=self.plan.max_steps)
            self.label = job.policy.label
        return run_episode(self.env, policy, self.plan, job.scene_id, job.episode, job.policy.label,
                           phase=job.policy.phase, measure=self.measure, video=job.video, video_fps=job.video_fps,
                           **record_context(self.spec))

    def close(self) -> None:
        self.env.close()


def _worker_main(conn: Any, spec: RunSpec, run_dir: str | None, plan: EvalPlan, index: int, count: int,
                 nice: int = 0) -> None:
    """A worker: build the runner, then run each job received until ``None`` or the parent is gone."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides; SIGTERM (its close) ends us
    if nice:
        try:
            os.nice(nice)
        except OSError:  # pragma: no cover - a platform without it runs at the parent's priority
            pass
    runner: _Runner | None = None
    try:
        runner = _Runner(spec, run_dir, plan, index, count)
        while True:
            try:
                job = conn.recv()
            except (EOFError, OSError):  # the parent is gone
                break
            if job is None:
                break
            record, top = runner.run(job)
            conn.send(("ok", record, top if job.want_map else None))
    except BaseException as err:  # noqa: BLE001 - sent to the parent, which raises it
        try:
            conn.send(("err", _portable(err), traceback.format_exc()))
        except (OSError, ValueError):  # the parent is gone
            pass
    finally:
        if runner is not None:
            try:
                runner.close()
            except Exception:  # noqa: BLE001, S110 - the error that matters went to the parent
                pass
        conn.close()


# ---------------------------------------------------------------------------------------------
# The parent
# ---------------------------------------------------------------------------------------------


def _where(job: EpisodeJob, plan: EvalPlan) -> str:
    return f"{job.policy.label} on {job.scene_id}, episode {job.episode + 1}/{plan.episodes}"


class Workers:
    """``n`` spawned worker processes, one job in flight each; ``nice`` lowers their priority
    (a worker that should only take what the parent leaves idle)."""

    def __init__(self, spec: RunSpec, run_dir: str | None, plan: EvalPlan, n: int, nice: int = 0):
        ctx: Any = mp.get_context("spawn")
        self.plan = plan
        self.conns: list[Any] = []
        self.procs: list[Any] = []
        try:
            for i in range(n):
                parent, child = ctx.Pipe()
                proc = ctx.Process(target=_worker_main, args=(child, spec, run_dir, plan, i, n, nice),
                                   name=f"semx-eval-{i}", daemon=True)
                start_ignoring_sigint(proc)
                child.close()
                self.conns.append(parent)
                self.procs.append(proc)
        except BaseException:
            self.close(abort=True)
            raise

    def send(self, i: int, job: EpisodeJob) -> None:
        try:
            self.conns[i].send(job)
        except (OSError, ValueError):
            self.procs[i].join(timeout=5)
            raise WorkerError(worker_stopped(f"eval worker {i} stopped", self.procs[i].exitcode,
                                             f"before {_where(job, self.plan)}")) from None

    def ready(self, busy: Sequence[int]) -> list[int]:
        """The busy workers with a reply waiting, or that stopped (blocks until one is)."""
        waiting = {self.conns[i]: i for i in busy}
        waiting.update({self.procs[i].sentinel: i for i in busy})
        return sorted({waiting[r] for r in wait(list(waiting))})

    def receive(self, i: int, job: EpisodeJob) -> tuple[EpisodeRecord, TopDownMap | None]:
        conn = self.conns[i]
        try:
            if not conn.poll():  # its sentinel fired and nothing came
                raise EOFError
            reply = conn.recv()
        except (EOFError, OSError):
            self.procs[i].join(timeout=5)
            raise WorkerError(worker_stopped(f"eval worker {i} stopped", self.procs[i].exitcode,
                                             f"while running {_where(job, self.plan)}")) from None
        if reply[0] == "ok":
            return reply[1], reply[2]
        err, tb = reply[1], reply[2]
        if isinstance(err, SemxError):
            raise err
        first = str(err).strip().splitlines()[0] if str(err).strip() else ""
        raise WorkerError(f"eval worker {i} failed while running {_where(job, self.plan)}: "
                          f"{type(err).__name__}: {first}", tb)

    def close(self, abort: bool) -> None:
        """Stop the workers: ask them to finish (``abort=False``), else terminate them at once."""
        if not abort:
            for conn in self.conns:
                try:
                    conn.send(None)
                except (OSError, ValueError):
                    pass
        reap(self.procs, self.conns, grace_s=0 if abort else 10, terminate=True)


def episode_jobs(policies: Sequence[PolicyJob], plan: EvalPlan, video: VideoRequest | None = None) -> list[EpisodeJob]:
    """Every episode to run, in the in-process order: policy, then scene, then episode."""
    jobs: list[EpisodeJob] = []
    for policy in policies:
        for si, scene_id in enumerate(plan.scenes):
            for ep in range(plan.episodes):
                jobs.append(EpisodeJob(len(jobs), policy, si, scene_id, ep,
                                       video=stem_for(video, policy.label, si, scene_id, ep, plan.episodes),
                                       video_fps=video.fps if video else 5.0))
    return jobs


class _Queue:
    """The jobs not yet sent, scene by scene, each scene's in (episode, policy) order."""

    def __init__(self, jobs: Sequence[EpisodeJob]):
        self.by_scene: collections.OrderedDict[str, collections.deque[EpisodeJob]] = collections.OrderedDict()
        for job in sorted(jobs, key=lambda j: (j.scene_index, j.episode, j.index)):
            self.by_scene.setdefault(job.scene_id, collections.deque()).append(job)
        self.mapped: set[str] = set()

    def __bool__(self) -> bool:
        return bool(self.by_scene)

    def take(self, scene: str | None, held: set[str]) -> EpisodeJob:
        """The next job of ``scene`` (the worker's loaded one); else of the first scene no other
        worker holds; else of the first scene left. The first job sent for a scene asks for its map."""
        if scene is None or scene not in self.by_scene:
            free = [s for s in self.by_scene if s not in held]
            scene = free[0] if free else next(iter(self.by_scene))
        chosen: str = scene
        queue = self.by_scene[chosen]
        job = queue.popleft()
        if not queue:
            del self.by_scene[chosen]
        if job.scene_id not in self.mapped:
            self.mapped.add(job.scene_id)
            job = dataclasses.replace(job, want_map=True)
        return job


def run_parallel(spec: RunSpec, run_dir: str | Path | None, policies: Sequence[PolicyJob], plan: EvalPlan,
                 workers: int, progress: ProgressFn | None = None, video: VideoRequest | None = None,
                 skip: Container[tuple[str, str, int]] = ()) -> tuple[list[EpisodeRecord], dict[str, TopDownMap]]:
    """Every policy's episodes on every planned scene over ``workers`` processes: the records in
    the in-process order and one top-down map per scene that ran an episode (see the module doc).
    ``skip``: the ``(label, scene, episode)`` episodes not to run (their records are known)."""
    wanted = [j for j in episode_jobs(policies, plan, video) if (j.policy.label, j.scene_id, j.episode) not in skip]
    jobs = [dataclasses.replace(j, index=i) for i, j in enumerate(wanted)]
    records: list[EpisodeRecord | None] = [None] * len(jobs)
    maps: dict[str, TopDownMap] = {}
    if not jobs:
        return [], maps
    n = max(1, min(int(workers), len(jobs)))
    queue = _Queue(jobs)
    pool = Workers(spec, str(run_dir) if run_dir is not None else None, plan, n)
    finished = False
    try:
        busy: dict[int, EpisodeJob] = {}
        scenes: list[str | None] = [None] * n
        done = 0

        def dispatch(i: int) -> None:
            job = queue.take(scenes[i], {s for w, s in enumerate(scenes) if w != i and w in busy and s})
            busy[i], scenes[i] = job, job.scene_id
            pool.send(i, job)
            _tell(progress, plan, job, 0, done, len(jobs))

        for i in range(n):
            if queue:
                dispatch(i)
        while busy:
            for i in pool.ready(list(busy)):
                job = busy.pop(i)
                record, top = pool.receive(i, job)
                records[job.index] = record
                if top is not None:
                    maps.setdefault(job.scene_id, top)
                done += 1
                _tell(progress, plan, job, record.steps, done, len(jobs))
                if queue:
                    dispatch(i)
        finished = True
    finally:
        pool.close(abort=not finished)
    out = [r for r in records if r is not None]
    return out, {s: maps[s] for s in plan.scenes if s in maps}


def _tell(progress: ProgressFn | None, plan: EvalPlan, job: EpisodeJob, step: int, done: int, total: int) -> None:
    if progress is not None:
        progress(EvalProgress(job.policy.label, job.scene_id, job.scene_index, len(plan.scenes), job.episode,
                              plan.episodes, step, plan.max_steps, done, total))
