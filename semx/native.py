"""What native code prints: C libraries (pybullet's EGL plugin, FFmpeg inside OpenCV) write to
file descriptors 1 and 2 directly, past Python's ``sys.stdout``; :func:`captured_output` takes
those lines so that they do not land in the middle of semx's own output."""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import tempfile
from typing import Iterator


@contextlib.contextmanager
def captured_output() -> Iterator[list[str]]:
    """What C code writes to file descriptors 1 and 2 inside the block, as lines."""
    lines: list[str] = []
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:  # no usable descriptors: nothing to capture
        yield lines
        return
    with tempfile.TemporaryFile() as tmp:
        try:
            os.dup2(tmp.fileno(), 1)
            os.dup2(tmp.fileno(), 2)
            yield lines
        finally:
            try:
                ctypes.CDLL(None).fflush(None)
            except (OSError, AttributeError):
                pass
            for fd, old in zip((1, 2), saved):
                os.dup2(old, fd)
                os.close(old)
            tmp.seek(0)
            lines += tmp.read().decode(errors="replace").splitlines()
