"""Checkpoints: atomic writes, rotation, shape checks and fallback to the previous good one.

A checkpoint is a ``torch.save`` of tensors and primitive containers only, so it loads with
``torch.load(weights_only=True)`` (no arbitrary code runs when a checkpoint is opened). Files in
``<run>/checkpoints/``:

* ``step-<global step>.pt``: written every ``train.checkpoint_every`` env steps, at each phase
  end and when a run is stopped; the newest ``train.keep_checkpoints`` are kept. These are what
  ``--resume`` continues from; they hold the replay buffer unless ``train.save_buffer`` is off.
* ``phase-<k>.pt``: written when phase ``k`` (1-based) ends: networks, targets, optimisers and
  counters, without the buffer. Evaluation loads these as "Phase k".
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import torch

from semx.errors import CheckpointError

FORMAT_VERSION = 1
_STEP_RE = re.compile(r"^step-(\d+)\.pt$")
_PHASE_RE = re.compile(r"^phase-(\d+)\.pt$")


def header(spec: Any, obs_shape: tuple[int, ...], action_shape: tuple[int, ...], term_names: list[str]) -> dict[str, Any]:
    """What identifies the run a checkpoint belongs to, checked when loading."""
    return {
        "format": FORMAT_VERSION,
        "spec_hash": spec.spec_hash(),
        "seed": int(spec.seed),
        "obs_shape": [int(s) for s in obs_shape],
        "action_shape": [int(s) for s in action_shape],
        "term_names": list(term_names),
        "phase_names": [p.name for p in spec.curriculum],
    }


def save_atomic(payload: dict[str, Any], path: str | Path) -> Path:
    """Write ``payload`` to ``path`` through a temp file and a rename: never a half-written file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as fh:
            out = _RecordingWriter(fh)
            try:
                torch.save(payload, out)
            except RuntimeError:
                # torch's zip writer reports a failed write (a full disk) as a RuntimeError about
                # a file position; the OSError underneath is the real reason
                if out.error is not None:
                    raise out.error from None
                raise
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


class _RecordingWriter:
    """A binary file for ``torch.save`` that keeps the first OSError its writes raised."""

    def __init__(self, fh: Any):
        self.fh = fh
        self.error: OSError | None = None
        self.name = getattr(fh, "name", "")

    def write(self, data: Any) -> int:
        try:
            written: int = self.fh.write(data)
            return written
        except OSError as err:
            self.error = self.error or err
            raise

    def flush(self) -> None:
        try:
            self.fh.flush()
        except OSError as err:
            self.error = self.error or err
            raise

    def __getattr__(self, name: str) -> Any:
        return getattr(self.fh, name)


def load(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint safely (``weights_only=True``); a damaged file is a CheckpointError."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many kinds for a truncated or foreign file
        raise CheckpointError(f"{path}: unreadable checkpoint ({type(err).__name__}: {err})") from None
    if not isinstance(data, dict) or not isinstance(data.get("header"), dict):
        raise CheckpointError(f"{path}: not a semx checkpoint")
    fmt = data["header"].get("format")
    if fmt != FORMAT_VERSION:
        raise CheckpointError(f"{path}: checkpoint format {fmt!r}, this semx reads format {FORMAT_VERSION}")
    for key in ("obs_shape", "action_shape", "term_names"):
        if not isinstance(data["header"].get(key), list):
            raise CheckpointError(f"{path}: not a semx checkpoint (its header has no {key})")
    return data


_TEMP_RE = re.compile(r"^\.(?:step|phase)-\d+\.pt\.tmp-\d+$")


def remove_stale_temp_files(folder: str | Path) -> list[Path]:
    """Delete the temp files of checkpoint writes that were killed (``kill -9`` mid-write):
    never a checkpoint, only the partial data of one that was never renamed into place."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    removed = []
    for path in folder.iterdir():
        if _TEMP_RE.match(path.name):
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed


def check_fits(data: dict[str, Any], obs_shape: tuple[int, ...], action_shape: tuple[int, ...], source: str = "") -> None:
    """Refuse a checkpoint whose observation or action shape differs from the spec's."""
    h = data["header"]
    where = f"{source}: " if source else ""
    if list(h["obs_shape"]) != [int(s) for s in obs_shape]:
        raise CheckpointError(
            f"{where}checkpoint observation shape {tuple(h['obs_shape'])} does not fit the spec's "
            f"{tuple(obs_shape)} (env.state_size differs?)"
        )
    if list(h["action_shape"]) != [int(s) for s in action_shape]:
        raise CheckpointError(
            f"{where}checkpoint action shape {tuple(h['action_shape'])} does not fit the spec's {tuple(action_shape)}"
        )


def step_checkpoints(folder: str | Path) -> list[Path]:
    """Periodic checkpoints, oldest first."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in folder.iterdir() if (m := _STEP_RE.match(p.name))]
    return [p for _, p in sorted(found)]


def phase_checkpoints(folder: str | Path) -> dict[int, Path]:
    """``{k: path}`` of the phase-end checkpoints (k is 1-based)."""
    folder = Path(folder)
    if not folder.is_dir():
        return {}
    return {int(m.group(1)): p for p in sorted(folder.iterdir()) if (m := _PHASE_RE.match(p.name))}


def load_latest(folder: str | Path, skipped: list[tuple[Path, str]] | None = None
                ) -> tuple[dict[str, Any], Path] | None:
    """The newest readable periodic checkpoint, or None.

    A damaged newer one is skipped; ``(path, reason)`` of each skipped file is appended to
    ``skipped`` when given, for the caller to report (nothing is printed or warned here).
    """
    for path in reversed(step_checkpoints(folder)):
        try:
            return load(path), path
        except CheckpointError as err:
            if skipped is not None:
                skipped.append((path, str(err)))
    return None


class CheckpointManager:
    """Writes step and phase checkpoints into one folder and rotates the step ones."""

    def __init__(self, folder: str | Path, keep: int = 3):
        self.folder = Path(folder)
        self.keep = int(keep)

    def save_step(self, payload: dict[str, Any], global_step: int) -> Path:
        path = save_atomic(payload, self.folder / f"step-{global_step:09d}.pt")
        for old in step_checkpoints(self.folder)[: -self.keep]:
            old.unlink(missing_ok=True)
        return path

    def save_phase(self, payload: dict[str, Any], phase_number: int) -> Path:
        return save_atomic(payload, self.folder / f"phase-{phase_number}.pt")
