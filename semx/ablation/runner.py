"""Running a grid: expand it, skip what is finished, run the rest on an executor, tabulate.

:func:`run_ablation` is what ``semx ablate`` calls. It returns an :class:`AblationResult`
(data only; the CLI prints it) and reports progress through a callback taking
:class:`GridProgress`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Literal, Sequence

from semx.ablation.grid import Cell, Grid, expand, load_grid
from semx.ablation.jobs import Job, TrialFn
from semx.ablation.store import ERROR_FILE, GridStore
from semx.ablation.table import counted, fig5, table3
from semx.errors import Problem, SemxError, SpecError
from semx.evaluation.tables import Table, write_tables

Executor = Literal["local", "ray"]
EXECUTORS = ("local", "ray")


@dataclass(frozen=True)
class GridProgress:
    """Where a grid run stands. ``eta_s`` is None until a trial of this session has finished."""

    total: int  # trials in the grid
    done: int  # completed, cached ones included
    failed: int
    running: int
    queued: int
    cached: int  # completed before this session
    eta_s: float | None
    elapsed_s: float
    event: str = ""  # what just happened, e.g. "cell 2 seed 1 failed: …"
    degraded: int = 0  # trained to the end, but on broken inputs (this session's)


ProgressFn = Callable[[GridProgress], None]


@dataclass
class AblationResult:
    grid: Grid
    cells: list[Cell]
    output: Path
    results: dict[str, dict[str, Any]]  # trial key -> stored result (finished trials only)
    statuses: dict[str, str]  # trial key -> completed | degraded | failed | partial | new
    dry_run: bool = False
    trained: int = 0  # trials that ran in this session (completed, degraded or failed)
    cached: int = 0  # completed trials found on disk and skipped (degraded ones too, with include_degraded)
    include_degraded: bool = False  # degraded trials count in Table 3 and are not trained again
    table: Table | None = None
    files: list[Path] = field(default_factory=list)
    executor_info: dict[str, Any] = field(default_factory=dict)
    wall_s: float = 0.0

    @property
    def failed(self) -> list[tuple[Cell, int, str, str]]:
        """``(cell, seed, key, error)`` of every failed trial."""
        out = []
        for cell in self.cells:
            for t in cell.trials:
                r = self.results.get(t.key)
                if r and r.get("status") == "failed":
                    out.append((cell, t.seed, t.key, str(r.get("error", ""))))
        return out

    @property
    def degraded(self) -> list[tuple[Cell, int, str, str]]:
        """``(cell, seed, key, degraded_reason)`` of every trial whose run's inputs were broken."""
        return [(cell, t.seed, t.key, str(r.get("degraded_reason", ""))) for cell in self.cells
                for t in cell.trials if (r := self.results.get(t.key)) and r.get("status") == "degraded"]

    @property
    def trials(self) -> int:
        return sum(len(c.trials) for c in self.cells)


def check_plugins(grid: Grid, cells: Sequence[Cell]) -> None:
    """Every plugin each cell names exists and takes its params; all problems at once."""
    from semx.registry import Registry, spec_plugin_problems

    registry = Registry()
    seen: set[tuple[str, str]] = set()
    problems: list[Problem] = []
    for cell in cells:
        for p in spec_plugin_problems(cell.spec, registry, source=grid.source):
            if (p.path, p.message) not in seen:
                seen.add((p.path, p.message))
                problems.append(Problem(p.source, p.path, f"{p.message} (in cell {cell.id}: {cell.label})"))
    if problems:
        raise SpecError(problems)


def _check_options(executor: str, workers: int | None, threads: int, max_failures: int, gpus: float,
                   address: str | None) -> None:
    problems = []
    if executor not in EXECUTORS:
        problems.append(f"--executor: {executor!r} is not one of {', '.join(EXECUTORS)}")
    if workers is not None and workers < 1:
        problems.append(f"--workers: must be ≥ 1, not {workers}")
    if threads < 1:
        problems.append(f"--threads: must be ≥ 1, not {threads}")
    if max_failures < 0:
        problems.append(f"--max-failures: must be ≥ 0, not {max_failures}")
    if gpus < 0:
        problems.append(f"--gpus-per-trial: must be ≥ 0, not {gpus}")
    if executor == "local" and (address or gpus):
        problems.append("--address and --gpus-per-trial are options of --executor ray")
    if problems:
        raise SemxError("; ".join(problems))


def seed_major(cells: Sequence[Any]) -> list[tuple[Any, Any]]:
    """``(cell, trial)`` pairs, every cell's first seed, then every cell's second, ...: a grid
    stopped part-way (a session's end, a Ctrl-C) leaves its cells at equal seed counts, paired
    by seed."""
    depth = max((len(c.trials) for c in cells), default=0)
    return [(c, t) for i in range(depth) for c in cells for t in c.trials[i:i + 1]]


def run_ablation(
    grid_path: str | Path,
    *,
    overrides: Sequence[str] = (),
    output_dir: str | Path | None = None,
    executor: str = "local",
    workers: int | None = None,
    threads: int = 1,
    gpus_per_trial: float = 0.0,
    address: str | None = None,
    max_failures: int = 1,
    dry_run: bool = False,
    progress: ProgressFn | None = None,
    trial_fn: TrialFn | None = None,
    include_degraded: bool = False,
) -> AblationResult:
    """Run (or, with ``dry_run``, only list) the grid's trials and write Table 3 and Fig. 5.

    Trials already ``completed`` in the output folder are skipped; failed, unfinished and
    ``degraded`` ones (trained on broken inputs; Table 3 leaves them out) are trained again, but
    with ``include_degraded`` degraded ones are kept and counted. Everything the grid names is
    checked before anything runs (a :class:`SpecError` listing all problems). ``workers``:
    processes for ``local`` (default: CPUs ÷ ``threads``), trials in flight for ``ray``.
    """
    t_start = time.perf_counter()
    _check_options(executor, workers, threads, max_failures, gpus_per_trial, address)
    if executor == "ray" and not dry_run:
        _require_ray()  # not installed: say so before anything is written
    grid, cells = _load_checked(grid_path, overrides)
    store = _open_store(grid, output_dir)
    trials = seed_major(cells)
    statuses = {t.key: store.status(t.key) for _, t in trials}
    results = {k: r for k in statuses if (r := store.result(k)) is not None}
    out = AblationResult(grid, cells, store.path, results, statuses, dry_run, include_degraded=include_degraded)
    if dry_run:
        out.wall_s = time.perf_counter() - t_start
        return out

    with store.lock():
        store.save_grid(cells, grid.source)
        jobs = [Job(t.key, c.id, t.seed, t.spec.model_dump(mode="json"), store.run_dir(t.key))
                for c, t in trials if statuses[t.key] not in counted(include_degraded)]
        out.cached = cached = len(trials) - len(jobs)
        tracker = _Tracker(len(trials), cached, len(jobs), progress, t_start, workers or _default_workers(threads))

        def on_finish(job: Job, msg: dict[str, Any]) -> None:
            record = _save_finished(store, job, msg, executor)
            results[job.key] = store.result(job.key) or record
            statuses[job.key] = record["status"]
            tracker.finished(job, record)

        tracker.report("")
        if jobs:
            out.executor_info = _execute(executor, jobs, store, workers=workers, threads=threads,
                                         gpus_per_trial=gpus_per_trial, address=address, max_failures=max_failures,
                                         on_start=tracker.started, on_finish=on_finish, trial_fn=trial_fn)
        out.trained = len(jobs)
        _write_outputs(out, store, cells, results)
    out.wall_s = time.perf_counter() - t_start
    return out


def _require_ray() -> None:
    from semx.ablation.ray_executor import import_ray

    import_ray()


def _write_outputs(out: AblationResult, store: GridStore, cells: list[Cell], results: dict[str, Any]) -> None:
    """Table 3 (in every table format) and Fig. 5 in the grid's folder, named in ``out``."""
    out.table = table3(cells, results, include_degraded=out.include_degraded)
    out.files = write_tables(store.path, [out.table])
    out.files.append(fig5(store.path / "fig5.png", cells, results, include_degraded=out.include_degraded))


def _load_checked(grid_path: str | Path, overrides: Sequence[str]) -> tuple[Grid, list[Cell]]:
    """The grid and its cells, with every cell's spec and every plugin the grid names checked."""
    grid = load_grid(grid_path, overrides)
    cells = expand(grid)
    check_plugins(grid, cells)
    return grid, cells


def _execute(executor: str, jobs: list[Job], store: GridStore, *, workers: int | None, threads: int,
             gpus_per_trial: float, address: str | None, max_failures: int, on_start: Callable[[Job], None],
             on_finish: Callable[[Job, dict[str, Any]], None], trial_fn: TrialFn | None) -> dict[str, Any]:
    """Run ``jobs`` on the chosen executor; Ray returns facts about its cluster, the local pool none."""
    if executor == "local":
        from semx.ablation.local import run_local

        run_local(jobs, workers=workers or _default_workers(threads), threads=threads,
                  max_failures=max_failures, on_start=on_start, on_finish=on_finish,
                  prepare=lambda job: store.prepare(job.key, keep_run=True), trial_fn=trial_fn)
        return {}
    from semx.ablation.ray_executor import run_ray

    for job in jobs:  # a folder with a checkpoint stays for a worker that can reach it
        store.prepare(job.key, keep_run=True)
    return run_ray(jobs, workers=workers, threads=threads, gpus_per_trial=gpus_per_trial,
                   address=address, max_failures=max_failures, on_start=on_start,
                   on_finish=on_finish, trial_fn=trial_fn, reach=store.reach_probe())


def _open_store(grid: Grid, output_dir: str | Path | None) -> GridStore:
    """The grid's output folder (``--output-dir`` or the grid's own); a file there is a spec problem."""
    store = GridStore(output_dir if output_dir is not None else grid.default_output_dir())
    if store.path.exists() and not store.path.is_dir():
        raise SpecError([Problem("--output-dir" if output_dir is not None else grid.source,
                                 "" if output_dir is not None else "output_dir",
                                 f"{store.path} is a file, not a folder")])
    return store


def _save_finished(store: GridStore, job: Job, msg: dict[str, Any], executor: str) -> dict[str, Any]:
    """Write a finished trial's record (and, from Ray, the files it shipped back); returns the record."""
    files = msg.pop("files", None)
    restarted = None
    if executor == "ray" and not msg.get("shared"):  # it ran elsewhere: its folder is what it shipped back
        if store.has_checkpoint(job.key):
            restarted = (f"{job.key}: the Ray worker cannot reach {store.run_dir(job.key)} (no shared folder), "
                         "so the trial started again instead of continuing its checkpoint")
        store.prepare(job.key)
        store.save_files(job.key, files or {})
    record: dict[str, Any] = {"cell": job.cell_id, "seed": job.seed, "executor": executor,
                              "attempts": msg.get("attempts", 1), "wall_s": msg.get("wall_s")}
    if restarted:
        record["restarted"] = restarted
    if msg.get("ok"):
        result = dict(msg["result"])
        if not result.get("degraded_reason"):
            result.pop("degraded_reason", None)
        record.update(status="degraded" if "degraded_reason" in result else "completed", **result)
    else:
        record.update(status="failed", error=msg.get("error", "unknown error"))
        if msg.get("traceback"):
            (job.run_dir / ERROR_FILE).parent.mkdir(parents=True, exist_ok=True)
            (job.run_dir / ERROR_FILE).write_text(msg["traceback"], encoding="utf-8")
    store.save_result(job.key, record)
    return record


def _default_workers(threads: int) -> int:
    import os

    return max(1, (os.cpu_count() or 1) // max(1, threads))


class _Tracker:
    """Counts trials as they start and finish, and estimates the time left."""

    def __init__(self, total: int, cached: int, todo: int, progress: ProgressFn | None, t0: float, slots: int):
        self.total, self.cached, self.progress, self.t0 = total, cached, progress, t0
        self.queued, self.running, self.done, self.failed, self.degraded = todo, 0, cached, 0, 0
        self.slots = max(1, slots)
        self.durations: list[float] = []
        self.starts: dict[str, float] = {}

    def eta(self) -> float | None:
        if not self.durations:
            return None
        mean = sum(self.durations) / len(self.durations)
        now = time.perf_counter()
        # what the running trials still need, then the queued ones in waves of `slots`
        left_running = [max(0.0, mean - (now - t)) for t in self.starts.values()]
        waves = -(-self.queued // self.slots)
        return (max(left_running) if left_running else 0.0) + waves * mean

    def report(self, event: str) -> None:
        if self.progress is not None:
            self.progress(GridProgress(self.total, self.done, self.failed, self.running, self.queued,
                                       self.cached, self.eta(), time.perf_counter() - self.t0, event,
                                       self.degraded))

    def started(self, job: Job) -> None:
        self.queued -= 1
        self.running += 1
        self.starts[job.key] = time.perf_counter()
        self.report(f"cell {job.cell_id} seed {job.seed} started")

    def finished(self, job: Job, record: dict[str, Any]) -> None:
        self.running -= 1
        t = self.starts.pop(job.key, None)
        status = record["status"]
        if t is not None and status != "failed":  # a quick failure says nothing of the rest
            self.durations.append(time.perf_counter() - t)
        if status == "completed":
            self.done += 1
            self.report(f"cell {job.cell_id} seed {job.seed} done")
        elif status == "degraded":
            self.degraded += 1
            self.report(f"cell {job.cell_id} seed {job.seed} degraded: {record.get('degraded_reason', '')}")
        else:
            self.failed += 1
            self.report(f"cell {job.cell_id} seed {job.seed} failed: {record.get('error', '')}")
