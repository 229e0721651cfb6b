"""Choosing pybullet's renderer: TinyRenderer, or the EGL plugin on a GPU or on the CPU.

``auto`` follows one rule, written down in ``docs/defaults.md`` ("Renderer"), never a timing:

* a GPU-backed EGL (``GL_RENDERER`` names no software rasteriser) is used at every resolution;
* a software EGL (Mesa's llvmpipe, softpipe or swrast; SwiftShader) is used for frames of at
  least :data:`SOFTWARE_EGL_MIN_PIXELS` pixels, where it renders faster than TinyRenderer
  (``benchmarks/render.py``); smaller frames use TinyRenderer, whose cost per frame is lower;
* without a loadable EGL plugin, TinyRenderer.

``SEMX_RENDERER=tiny|egl`` in the environment decides what ``auto`` picks, in this process and
in every process it starts: semx sets it itself so that a resumed run and every env worker
render as the run did first (see :func:`pinned`). Whichever renderer starts, it draws a probe
scene first and refuses frames that are all far plane or all one colour
(:func:`semx.scenes.world.BulletWorld.self_check`).

The EGL plugin renders a 4096×4096 shadow map before every frame even when ``getCameraImage``
asks for no shadows, which on a CPU is most of a small frame's cost; semx switches that pass
off (:func:`_switch_off_shadow_pass`), which leaves frames rendered with ``shadow=0`` as they
were.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import os
import pkgutil
import struct
import sys
from dataclasses import dataclass
from typing import Any, Iterator, Literal

from semx.errors import SemxError
from semx.native import captured_output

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


#: a software EGL is used by ``auto`` for frames of at least this many pixels (320×240):
#: below it TinyRenderer is faster (benchmarks/render.py, docs/benchmarks.md "Rendering")
SOFTWARE_EGL_MIN_PIXELS = 320 * 240

#: the environment variable that decides what ``auto`` picks (see the module docstring)
PIN_VARIABLE = "SEMX_RENDERER"

_SOFTWARE_GL = ("llvmpipe", "softpipe", "swrast", "swiftshader", "software rasterizer")


@dataclass(frozen=True)
class Choice:
    """The renderer a world uses, and why."""

    name: str  # "tiny" | "egl"
    reason: str  # one line, e.g. "auto: software EGL (llvmpipe ...) at 640x480 >= 320x240"
    device: str = ""  # GL_RENDERER of the EGL context ("" for TinyRenderer)


def is_software(gl_renderer: str) -> bool:
    """Whether a ``GL_RENDERER`` string names a software rasteriser rather than a GPU."""
    low = gl_renderer.lower()
    return any(name in low for name in _SOFTWARE_GL)


def _egl_plugin_file() -> str | None:
    loader = pkgutil.get_loader("eglRenderer")
    # typeshed types get_loader() as LoaderProtocol, which lacks get_filename; the eglRenderer
    # extension module is loaded by an ExtensionFileLoader, which has it.
    return loader.get_filename() if loader is not None else None  # type: ignore[attr-defined]


def load_egl(client: int) -> tuple[int, str]:
    """Load the EGL plugin into ``client``: ``(plugin id, GL_RENDERER)``; the id is < 0 when it
    does not load."""
    p = import_pybullet()

    path = _egl_plugin_file()
    # Mesa's llvmpipe samples textures without mipmaps and without filtering, as TinyRenderer
    # does, so both renderers show the same texture detail (keypoint counts depend on it); a GPU
    # ignores the variable
    os.environ.setdefault("LP_PERF", "no_mipmap,no_linear")
    with captured_output() as lines:
        if path is not None:
            plugin = int(p.loadPlugin(path, "_eglRendererPlugin", physicsClientId=client))
        else:
            plugin = int(p.loadPlugin("eglRendererPlugin", physicsClientId=client))
    device = next((ln.split("=", 1)[1].strip() for ln in lines if ln.startswith("GL_RENDERER=")), "")
    if plugin >= 0 and path is not None:
        _switch_off_shadow_pass(path)
    return plugin, device


def egl_device() -> str | None:
    """``GL_RENDERER`` of the EGL context pybullet's plugin makes here (``""`` when it names
    none), or None when the plugin does not load; a throwaway client."""
    p = import_pybullet()
    client = int(p.connect(p.DIRECT))
    try:
        plugin, device = load_egl(client)
    finally:
        disconnect(client)
    return device if plugin >= 0 else None


def _symbol_offset(path: str, name: bytes) -> int | None:
    """The address of the symbol ``name`` relative to the load base of the ELF64 shared object
    ``path`` (from its full symbol table), or None."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:  # 64-bit little-endian only
        return None
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)]
    for sec in sections:
        if sec[1] != 2:  # SHT_SYMTAB
            continue
        strtab = sections[sec[6]]
        for off in range(sec[4], sec[4] + sec[5], 24):
            st_name, st_info, _, _, st_value, st_size = struct.unpack_from("<IBBHQQ", data, off)
            end = data.index(b"\0", strtab[4] + st_name)
            if st_size == 1 and st_info & 0xF == 1 and data[strtab[4] + st_name:end] == name:
                return int(st_value)
    return None


def _load_base(path: str) -> int | None:
    real = os.path.realpath(path)
    try:
        with open("/proc/self/maps", encoding="utf-8") as f:
            for line in f:
                fields = line.split()
                if len(fields) >= 6 and int(fields[2], 16) == 0 and os.path.realpath(fields[5]) == real:
                    return int(fields[0].split("-")[0], 16)
    except OSError:
        return None
    return None


_shadow_pass_off: dict[str, bool] = {}


def _switch_off_shadow_pass(path: str) -> bool:
    """Switch off the plugin's shadow-map pass (its ``useShadowMap`` flag); True when it is off.

    The flag is a one-byte global of the plugin library that pybullet gives no call for. It is
    found in the library's symbol table and changed only if it reads 0 or 1 (the values it can
    have); anything unexpected leaves the plugin as it is (slower, same frames). It is set at
    every load: a library unloaded with its last client comes back with the flag on."""
    if os.environ.get("SEMX_EGL_SHADOW_PASS") == "1" or not sys.platform.startswith("linux"):
        return False
    done = False
    try:
        offset, base = _cached_offset(path), _load_base(path)
        if offset is not None and base is not None:
            flag = ctypes.c_uint8.from_address(base + offset)
            if flag.value in (0, 1):
                flag.value = 0
                done = True
    except (OSError, ValueError, struct.error):
        done = False
    _shadow_pass_off[path] = done
    return done


@functools.cache
def _cached_offset(path: str) -> int | None:
    return _symbol_offset(path, b"useShadowMap")


def shadow_pass_off() -> bool:
    """Whether the loaded EGL plugin's shadow-map pass is off (False before it is loaded)."""
    return any(_shadow_pass_off.values())


def _auto_rule(device: str, width: int, height: int) -> tuple[bool, str]:
    """``(use EGL, reason)`` for an EGL context on ``device`` and frames of ``width``×``height``."""
    if not is_software(device):
        return True, f"auto: GPU EGL ({device or 'unnamed device'})"
    size = f"{width}x{height}"
    if width * height >= SOFTWARE_EGL_MIN_PIXELS:
        return True, f"auto: software EGL ({device}) at {size}, at least {SOFTWARE_EGL_MIN_PIXELS} pixels"
    return False, (f"auto: TinyRenderer, as software EGL ({device}) is slower below "
                   f"{SOFTWARE_EGL_MIN_PIXELS} pixels ({size})")


#: GL_RENDERER of this machine's EGL once a plugin has loaded here ("" when it would not load)
_egl_device: str | None = None


def _connect() -> int:
    p = import_pybullet()
    return int(p.connect(p.DIRECT))


def disconnect(client: int) -> None:
    """Disconnect ``client``, keeping the EGL plugin's goodbye line out of semx's output."""
    p = import_pybullet()
    with captured_output():
        p.disconnect(client)


def open_client(wanted: str, width: int = 640, height: int = 480) -> tuple[int, Choice, int]:
    """A new ``DIRECT`` client rendering with ``wanted`` (``auto | tiny | egl``) for frames of
    ``width``×``height``: ``(client, choice, EGL plugin id or -1)`` (the rule: module docstring).

    ``egl`` that cannot load raises :class:`SemxError`; ``auto`` falls back to ``tiny``.
    """
    global _egl_device
    pin = os.environ.get(PIN_VARIABLE, "").strip().lower()
    given = ""  # the reason semx gave with its own pin
    if wanted == "auto" and pin in ("tiny", "egl"):
        wanted, why, given = pin, f"{PIN_VARIABLE}={pin}", os.environ.get(PIN_REASON_VARIABLE, "")
    elif wanted == "auto" and pin:
        raise SemxError(f"{PIN_VARIABLE}: must be tiny or egl, not {pin!r}")
    else:
        why = "asked for"
    if wanted == "auto" and _egl_device is not None:  # this machine's EGL is known: no trial load
        use, reason = _auto_rule(_egl_device, width, height) if _egl_device else (False, _NO_EGL)
        if not use:
            return _connect(), Choice("tiny", reason, _egl_device), -1
    client = _connect()
    if wanted == "tiny":
        return client, Choice("tiny", given or f"tiny: {why}"), -1
    plugin, device = load_egl(client)
    _egl_device = device if plugin >= 0 else ""
    if plugin < 0:
        if wanted == "egl":
            disconnect(client)
            raise SemxError(f"renderer: 'egl' ({why}) but pybullet's eglRendererPlugin failed to load "
                            "(no EGL library or device; `semx doctor` tells more)")
        return client, Choice("tiny", _NO_EGL), -1
    if wanted == "egl":
        return client, Choice("egl", given or f"egl: {why} ({device or 'unnamed device'})", device), plugin
    use, reason = _auto_rule(device, width, height)
    if use:
        return client, Choice("egl", reason, device), plugin
    # a client whose renderer plugin was unloaded draws nothing with TinyRenderer: a fresh one
    disconnect(client)
    return _connect(), Choice("tiny", reason, device), -1


_NO_EGL = "auto: TinyRenderer, as pybullet's EGL plugin does not load here"


#: the reason behind a pin semx set itself, so that what ``auto`` then picks says why
PIN_REASON_VARIABLE = "SEMX_RENDERER_REASON"


@contextlib.contextmanager
def pinned(renderer: str | None, reason: str = "") -> Iterator[None]:
    """Inside the block, ``auto`` picks ``renderer`` (``tiny`` or ``egl``) here and in every
    process started here (env workers), and gives ``reason`` as its own. None or ``auto`` pins
    nothing, and a :data:`PIN_VARIABLE` the user set themselves is left as it is (theirs decides)."""
    if renderer not in ("tiny", "egl") or os.environ.get(PIN_VARIABLE):
        yield
        return
    os.environ[PIN_VARIABLE] = renderer
    if reason:
        os.environ[PIN_REASON_VARIABLE] = reason
    try:
        yield
    finally:
        os.environ.pop(PIN_VARIABLE, None)
        os.environ.pop(PIN_REASON_VARIABLE, None)


def resolve_auto(width: int, height: int) -> Choice:
    """What ``auto`` picks on this machine for frames of ``width``×``height`` (a throwaway
    client, so a run can pin the choice before its env workers start)."""
    client, choice, _ = open_client("auto", width, height)
    disconnect(client)
    return choice
