"""A grid's output folder: one run folder per trial, keyed by the hash of its resolved spec.

::

    <output>/
      grid.json              the cells as expanded: id, choices, info, seeds and trial keys
      runs/<spec hash>/      an ordinary run folder (spec.yaml, metadata.json, metrics.jsonl,
                             checkpoints/phase-<k>.pt, eval/episodes.jsonl) plus result.json
      table3.csv|json|md     Table 3
      fig5.png               its bar plots

``result.json`` is written last and only by the driver: ``status: completed`` with the summary,
``status: degraded`` with the summary and the ``degraded_reason`` of a run whose inputs were
broken (a VLM that failed, broken frames: :func:`semx.training.health.degraded_reason`), or
``status: failed`` with the error. A trial whose folder has no ``result.json`` (its worker
was killed, or the driver was) is not finished; it is cleared and trained again, as is a failed
one and, unless the grid runs with ``include_degraded``, a degraded one. Since the key is the
hash of everything that defines the trial, a changed grid gets new keys and never reuses a
stale result.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path
from typing import Any, Iterable, Iterator

from semx.errors import RunError

RESULT_FILE = "result.json"
ERROR_FILE = "error.txt"
GRID_FILE = "grid.json"
RUNS_DIR = "runs"
LOCK_FILE = ".ablate.lock"
REACH_FILE = ".reach"
#: the statuses of a finished trial's result.json
FINISHED = ("completed", "degraded", "failed")


def write_json_atomic(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


class GridStore:
    """Where a grid's trials and tables live."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def run_dir(self, key: str) -> Path:
        return self.path / RUNS_DIR / key

    def result(self, key: str) -> dict[str, Any] | None:
        """The trial's stored result, or None when it has not finished (or the file is damaged)."""
        p = self.run_dir(key) / RESULT_FILE
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return data if isinstance(data, dict) and data.get("status") in FINISHED else None

    def status(self, key: str) -> str:
        """``completed``, ``degraded``, ``failed``, ``partial`` (a folder without a result) or ``new``."""
        found = self.result(key)
        if found is not None:
            return str(found["status"])
        return "partial" if self.run_dir(key).exists() else "new"

    def prepare(self, key: str, keep_run: bool = False) -> Path:
        """The trial's run folder made ready for a (re)try: emptied, or with ``keep_run``, where it
        holds a checkpoint, kept for the trial to continue (:func:`semx.ablation.trial.continuation`
        decides whether it can) with only the last attempt's outcome removed."""
        path = self.run_dir(key)
        if keep_run and self.has_checkpoint(key):
            for name in (RESULT_FILE, ERROR_FILE):
                (path / name).unlink(missing_ok=True)
        elif path.exists():
            shutil.rmtree(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    def has_checkpoint(self, key: str) -> bool:
        """Whether the trial's folder holds a checkpoint (of an attempt cut short, or finished)."""
        return any((self.run_dir(key) / "checkpoints").glob("*.pt"))

    def save_result(self, key: str, data: dict[str, Any]) -> None:
        data = {**data, "key": key, "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        write_json_atomic(self.run_dir(key) / RESULT_FILE, data)

    def save_files(self, key: str, files: dict[str, bytes]) -> None:
        """Unpack a run folder shipped back from a remote worker (relative path → bytes)."""
        root = self.run_dir(key).resolve()
        for rel, blob in files.items():
            target = (root / rel).resolve()
            if root not in target.parents:
                raise RunError(f"{rel}: a shipped file outside its run folder")
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(blob)

    def reach_probe(self) -> tuple[str, str]:
        """``(path, token)``: a file in the grid's folder holding a fresh random token. A worker
        that reads the token there sees this folder (a shared file system, or this machine) and
        can run a trial in its run folder, so a trial cut short continues from its checkpoint."""
        import secrets

        token = secrets.token_hex(16)
        path = (self.path / REACH_FILE).resolve()
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(token, encoding="utf-8")
        return str(path), token

    def save_grid(self, cells: Iterable[Any], source: str) -> None:
        write_json_atomic(self.path / GRID_FILE, {
            "source": source,
            "cells": [{"id": c.id, "choices": c.choices, "info": c.info, "label": c.label,
                       "input_shape": c.input_shape, "reward_type": c.reward_type,
                       "trials": [{"seed": t.seed, "key": t.key} for t in c.trials]} for c in cells],
        })

    def lock(self) -> GridLock:
        return GridLock(self.path / LOCK_FILE)


def pack_run(path: str | Path, skip: tuple[str, ...] = ("step-",)) -> dict[str, bytes]:
    """A run folder's files as relative path → bytes, without step checkpoints (replay buffers)."""
    root = Path(path)
    out: dict[str, bytes] = {}
    for p in sorted(root.rglob("*")):
        if p.is_file() and not any(p.name.startswith(s) for s in skip):
            out[p.relative_to(root).as_posix()] = p.read_bytes()
    return out


class GridLock:
    """One ``semx ablate`` per output folder at a time (an advisory ``flock``)."""

    def __init__(self, path: Path):
        self.path = path
        self.fh: Any = None

    def __enter__(self) -> GridLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fh = open(self.path, "a+", encoding="utf-8")
        try:
            import fcntl

            fcntl.flock(self.fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except ImportError:  # pragma: no cover - not POSIX: no lock
            pass
        except OSError:
            self.fh.close()
            raise RunError(f"{self.path.parent}: another `semx ablate` is running on this output folder") from None
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.fh is not None:
            self.fh.close()


def iter_keys(cells: Iterable[Any]) -> Iterator[str]:
    for c in cells:
        for t in c.trials:
            yield t.key
