"""What the runner hands an executor, and what an executor reports back.

An executor gets a list of :class:`Job` and two callbacks: ``on_start(job)`` when a trial starts
running and ``on_finish(job, outcome)`` when it is over. An outcome is a plain mapping::

    {"ok": True, "result": {...}, "attempts": n, "wall_s": s, "files": {...}?}
    {"ok": False, "error": "Type: message", "traceback": "...", "attempts": n, "wall_s": s}

``files`` (relative path → bytes) comes from executors whose workers may run on another machine:
the run folder is shipped back to the driver rather than written where it cannot be read.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

from semx.envpool import UNGUARDED_EXIT, UNGUARDED_HINT

TrialFn = Callable[[Mapping[str, Any], Path, int], dict[str, Any]]
StartFn = Callable[["Job"], None]
FinishFn = Callable[["Job", dict[str, Any]], None]


@dataclass(frozen=True)
class Job:
    key: str
    cell_id: int
    seed: int
    spec_data: dict[str, Any]  # the resolved spec as JSON data
    run_dir: Path  # where the driver keeps the trial's run folder


def describe_exit(code: int | None) -> str:
    """``exit code 3`` / ``killed by SIGKILL`` for a process's exit code."""
    if code is None:
        return "still running"
    if code < 0:
        import signal

        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    if code == UNGUARDED_EXIT:
        return f"exit code {code}: {UNGUARDED_HINT}"
    return f"exit code {code}"
