"""Choosing pybullet's renderer: TinyRenderer on the CPU, or the EGL plugin on a GPU.

``auto`` picks EGL only when a GPU-backed EGL is present: a GPU device node exists
(``/dev/nvidia*`` or ``/dev/dri/renderD*``) and pybullet's ``eglRendererPlugin`` loads. A
software EGL (Mesa llvmpipe) is slower than TinyRenderer, so without a GPU node ``auto`` never
tries it.
"""

from __future__ import annotations

import ctypes
import glob
import os
import pkgutil
import sys
from typing import Any, Literal

from semx.errors import SemxError

RendererName = Literal["auto", "tiny", "egl"]


def import_pybullet() -> Any:
    """Import pybullet without the build-time banner its C module prints on stderr.

    The banner would otherwise open every command's error output, where semx's own one-line
    errors belong. The C stdio buffers are flushed while the descriptor still points at
    /dev/null, so nothing leaks later.
    """
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    sys.stderr.flush()
    try:
        saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    except OSError:  # no usable stdout file descriptor: import plainly
        import pybullet

        return pybullet
    try:
        os.dup2(devnull, 2)
        import pybullet

        try:
            ctypes.CDLL(None).fflush(None)
        except (OSError, AttributeError):
            pass
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    return pybullet


def gpu_device_present() -> bool:
    return bool(glob.glob("/dev/nvidia[0-9]*") or glob.glob("/dev/dri/renderD*"))


def _egl_plugin_file() -> str | None:
    loader = pkgutil.get_loader("eglRenderer")
    # typeshed types get_loader() as LoaderProtocol, which lacks get_filename; the eglRenderer
    # extension module is loaded by an ExtensionFileLoader, which has it.
    return loader.get_filename() if loader is not None else None  # type: ignore[attr-defined]


def load_egl(client: int) -> int:
    """Load the EGL plugin into ``client``; returns the plugin id (< 0 on failure)."""
    p = import_pybullet()

    path = _egl_plugin_file()
    if path is not None:
        plugin = p.loadPlugin(path, "_eglRendererPlugin", physicsClientId=client)
    else:
        plugin = p.loadPlugin("eglRendererPlugin", physicsClientId=client)
    return int(plugin)


def choose(client: int, wanted: str) -> tuple[str, int]:
    """``(renderer name, plugin id or -1)`` for ``wanted`` in ``auto | tiny | egl``.

    ``egl`` that cannot load raises :class:`SemxError`; ``auto`` falls back to ``tiny``.
    """
    if wanted == "tiny":
        return "tiny", -1
    if wanted == "egl" or (wanted == "auto" and gpu_device_present()):
        plugin = load_egl(client)
        if plugin >= 0:
            return "egl", plugin
        if wanted == "egl":
            raise SemxError("renderer: 'egl' requested but pybullet's eglRendererPlugin failed to load")
    return "tiny", -1


def probe_renderers() -> dict[str, tuple[bool, str]]:
    """What this machine offers: ``{"tiny": (ok, detail), "egl": (ok, detail)}``."""
    p = import_pybullet()

    out = {"tiny": (True, "pybullet TinyRenderer (CPU)")}
    if not gpu_device_present():
        out["egl"] = (False, "no GPU device node (/dev/nvidia*, /dev/dri/renderD*)")
        return out
    client = p.connect(p.DIRECT)
    try:
        plugin = load_egl(client)
        out["egl"] = (plugin >= 0, "eglRendererPlugin loaded" if plugin >= 0 else "eglRendererPlugin failed to load")
    finally:
        p.disconnect(client)
    return out
