"""Which pybullet renderers this machine can use, and how to pick one.

TinyRenderer (pybullet's software rasteriser) works everywhere. The EGL plugin renders on a
GPU through a headless EGL context; it is only worth using when the EGL device is backed by a
GPU (on a machine without one it would fall back to a slow software EGL, or fail).
"""

from __future__ import annotations

import glob
import os


def gpu_egl_present() -> tuple[bool, str]:
    """Whether a GPU-backed EGL is likely present (an NVIDIA or DRM render node plus libEGL)."""
    nodes = glob.glob("/dev/nvidia[0-9]*") + glob.glob("/dev/dri/renderD*")
    if not nodes:
        return False, "no GPU device node (/dev/nvidia*, /dev/dri/renderD*)"
    libs = [p for pat in ("/usr/lib/x86_64-linux-gnu/libEGL*.so*", "/usr/lib64/libEGL*.so*", "/usr/lib/libEGL*.so*")
            for p in glob.glob(pat)]
    if not libs:
        return False, f"GPU node {nodes[0]} but no libEGL found"
    return True, f"GPU node {nodes[0]}, {os.path.basename(libs[0])}"


def probe_renderers() -> dict[str, tuple[bool, str]]:
    """``{"tiny": (ok, detail), "egl": (ok, detail)}`` for `semx doctor`."""
    import pybullet

    out: dict[str, tuple[bool, str]] = {"tiny": (True, f"pybullet {pybullet.getAPIVersion()} software rasteriser")}
    present, detail = gpu_egl_present()
    if not present:
        out["egl"] = (False, detail)
        return out
    client = pybullet.connect(pybullet.DIRECT)
    try:
        import pkgutil

        egl = pkgutil.get_loader("eglRenderer")
        plugin = pybullet.loadPlugin(egl.get_filename(), "_eglRendererPlugin", physicsClientId=client) if egl else -1
        out["egl"] = (plugin >= 0, detail if plugin >= 0 else f"{detail}; eglRenderer plugin failed to load")
    finally:
        pybullet.disconnect(client)
    return out


def choose_renderer(requested: str) -> str:
    """Resolve ``auto | tiny | egl`` to the renderer to use: ``"tiny"`` or ``"egl"``."""
    if requested == "tiny":
        return "tiny"
    present, detail = gpu_egl_present()
    if requested == "egl" and not present:
        from semx.errors import SemxError

        raise SemxError(f"env.renderer: 'egl' requested but {detail}; use 'auto' or 'tiny'")
    return "egl" if present else "tiny"
