"""Choosing pybullet's renderer: TinyRenderer on the CPU, or the EGL plugin on a GPU.

``auto`` picks EGL only when a GPU-backed EGL is present: a GPU device node exists
(``/dev/nvidia*`` or ``/dev/dri/renderD*``) and pybullet's ``eglRendererPlugin`` loads. A
software EGL (Mesa llvmpipe) is slower than TinyRenderer, so without a GPU node ``auto`` never
tries it.
"""

from __future__ import annotations

import glob
import pkgutil
from typing import Literal

from semx.errors import SemxError

RendererName = Literal["auto", "tiny", "egl"]


def gpu_device_present() -> bool:
    return bool(glob.glob("/dev/nvidia[0-9]*") or glob.glob("/dev/dri/renderD*"))


def _egl_plugin_file() -> str | None:
    loader = pkgutil.get_loader("eglRenderer")
    return loader.get_filename() if loader is not None else None  # type: ignore[union-attr]


def load_egl(client: int) -> int:
    """Load the EGL plugin into ``client``; returns the plugin id (< 0 on failure)."""
    import pybullet as p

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
    import pybullet as p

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
