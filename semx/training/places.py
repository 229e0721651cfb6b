"""Where a run folder goes: its default name and a check of the output folder (torch-free, for
``semx validate`` too)."""

from __future__ import annotations

import errno
import os
import re
import time
from pathlib import Path

from semx.errors import MAX_PATH_CHARS, Problem, SpecError, shorten


def check_output_dir(path: str | os.PathLike[str], source: str, field: str) -> None:
    """Refuse an output folder that cannot be one (a file, or below a file; a name too long;
    a folder that cannot be searched), as ``source: field: message``. Writes nothing."""
    target = Path(path)
    shown = shorten(str(path), MAX_PATH_CHARS, middle=True)
    try:
        current = target
        while not current.exists():
            if current.parent == current:
                return
            current = current.parent
        if not current.is_dir():
            what = "is a file" if current == target else f"is inside {shorten(str(current), MAX_PATH_CHARS, middle=True)!r}, a file"
            raise SpecError([Problem(source, field, f"{shown!r} {what}, not a folder")])
    except OSError as err:
        reason = "file name too long" if err.errno == errno.ENAMETOOLONG else (err.strerror or str(err))
        raise SpecError([Problem(source, field, f"{shown!r}: {reason}")]) from None


def default_run_name(spec_name: str | None, source: str | None) -> str:
    """The run name when no ``--name`` is given: the spec's ``name``, else the spec file's stem
    made safe for a folder name (``my run.yaml`` -> ``my-run-<time>``), then the time."""
    if spec_name:
        return spec_name
    stem = Path(source).stem if source else "quickstart"
    stem = re.sub(r"[^A-Za-z0-9_.\-]+", "-", stem).strip("-.")[:80] or "spec"
    return f"{stem}-{time.strftime('%Y%m%d-%H%M%S')}"
