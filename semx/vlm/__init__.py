"""VLM backends, the default prompt and the record/replay answer cache."""

from __future__ import annotations

import os
import re
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

from semx.protocols import PluginContext, VlmBackend, VlmRequest, VlmResult

if TYPE_CHECKING:
    from semx.registry import Registry
    from semx.spec import VlmSpec
    from semx.vlm.cache import CachedBackend

#: environment variables whose names contain one of these are treated as secrets
_SECRET_WORDS = ("KEY", "TOKEN", "SECRET", "PASSWORD")

#: a run of this many characters of a secret is scrubbed wherever it appears
SECRET_FRAGMENT = 8

#: what API keys look like, whoever's they are: masked (``sk-M****1e5b``), whole
#: (``sk-proj-...``), or as a bearer token
_KEY_SHAPES = (
    re.compile(r"[A-Za-z0-9_\-]{0,40}\*{3,}[A-Za-z0-9_\-]{2,}"),
    re.compile(r"\b(?:sk|rk|pk)-[A-Za-z0-9_\-]{8,}"),
    re.compile(r"(?i)\bbearer\s+[A-Za-z0-9._~+/\-]{8,}=*"),
)


def scrub_text(text: str, secrets: Sequence[str] = ()) -> str:
    """``text`` with each secret, any run of :data:`SECRET_FRAGMENT` of its characters, and
    anything shaped like an API key (see ``_KEY_SHAPES``) replaced by ``***``."""
    if not text:
        return text
    grams = {s[i:i + SECRET_FRAGMENT] for s in secrets if len(s) >= SECRET_FRAGMENT
             for i in range(len(s) - SECRET_FRAGMENT + 1)}
    if grams:
        hidden = bytearray(len(text))
        for j in range(len(text) - SECRET_FRAGMENT + 1):
            if text[j:j + SECRET_FRAGMENT] in grams:
                hidden[j:j + SECRET_FRAGMENT] = b"\x01" * SECRET_FRAGMENT
        if any(hidden):
            out, j = [], 0
            while j < len(text):
                if hidden[j]:
                    while j < len(text) and hidden[j]:
                        j += 1
                    out.append("***")
                else:
                    out.append(text[j])
                    j += 1
            text = "".join(out)
    for shape in _KEY_SHAPES:
        text = shape.sub("***", text)
    return text


def env_secrets(names: Sequence[str] = ()) -> list[str]:
    """Values of secret-looking environment variables (and of those in ``names``), 8+ characters."""
    return [value for name, value in os.environ.items()
            if len(value) >= SECRET_FRAGMENT and (name in names or any(w in name.upper() for w in _SECRET_WORDS))]


def scrub_secrets(text: str, names: Sequence[str] = ()) -> str:
    """``text`` with the values of secret-looking environment variables (and ``names``), their
    fragments and anything key-shaped as ``***`` (see :func:`scrub_text`)."""
    return scrub_text(text, env_secrets(names))


def scrub_result(result: VlmResult, names: Sequence[str] = ()) -> VlmResult:
    """``result`` with secrets scrubbed from its ``reason`` (a reply can echo a key)."""
    import dataclasses

    clean = scrub_secrets(result.reason, names)
    return result if clean == result.reason else dataclasses.replace(result, reason=clean)


def internal_failure(err: BaseException, key_env: Any = None) -> VlmResult:
    """``VlmResult(ok=False, error="internal")`` for an exception a VLM backend let out.

    ``reason`` keeps the exception type and a short message, with secrets scrubbed.
    """
    names = [key_env] if isinstance(key_env, str) else []
    return VlmResult(ok=False, error="internal", reason=scrub_secrets(f"{type(err).__name__}: {err}", names)[:300])


# --------------------------------------------------------------------------------------------
# Stopping a run while a request waits (Ctrl-C must not wait up to timeout_s)
# --------------------------------------------------------------------------------------------

_CANCEL = threading.Event()

#: how often a waiting request looks whether the run is stopping, seconds
CANCEL_POLL_S = 0.05


class RequestCancelled(Exception):
    """:func:`cancel_requests` was called while :func:`call_interruptibly` waited."""


def cancel_requests() -> None:
    """Make every request waiting in :func:`call_interruptibly` (and every later one) give up at
    once. ``semx train``'s signal handler calls it on the first Ctrl-C or SIGTERM."""
    _CANCEL.set()


def clear_cancel() -> None:
    """Let requests wait again (a new run in the same process)."""
    _CANCEL.clear()


def cancelled() -> bool:
    return _CANCEL.is_set()


def wait_or_cancelled(seconds: float) -> bool:
    """Sleep ``seconds`` (a retry's backoff); True at once when the run is stopping."""
    return _CANCEL.wait(max(0.0, float(seconds)))


def call_interruptibly(fn: Callable[[], Any]) -> Any:
    """``fn()`` run in a worker thread while this thread waits for it or for :func:`cancel_requests`.

    Returns what ``fn`` returns or raises what it raises; raises :class:`RequestCancelled` when
    the run is stopping (before ``fn`` starts, or within :data:`CANCEL_POLL_S` of the call). The
    abandoned worker (a daemon thread) ends with its own timeout; its outcome is dropped.
    A blocking socket read in the main thread cannot be interrupted portably by a signal
    handler that returns, and raising from the handler would cross the HTTP client's own
    ``except Exception`` (the client turns it into a connection error); a thread avoids both.
    """
    if _CANCEL.is_set():
        raise RequestCancelled("the run is stopping; the request was not sent")
    done = threading.Event()
    box: dict[str, Any] = {}

    def work() -> None:
        try:
            box["value"] = fn()
        except BaseException as err:  # noqa: BLE001 - handed to the waiting thread
            box["error"] = err
        finally:
            done.set()

    threading.Thread(target=work, name="semx-vlm-request", daemon=True).start()
    while not done.wait(CANCEL_POLL_S):
        if _CANCEL.is_set():
            raise RequestCancelled("the run is stopping; the reply was not waited for")
    if "error" in box:
        raise box["error"]
    return box["value"]


class UnbuiltBackend:
    """The identity (``backend_name``, ``model``) of a backend a replay cache never calls.

    It is built on the first :meth:`query` only (a replay cache makes none), so replaying needs
    none of what building it needs (an API key, a server).
    """

    def __init__(self, backend_name: str, model: str, build: Callable[[], VlmBackend]):
        self.backend_name, self.model = backend_name, model
        self.params = None
        self._build = build
        self.built: VlmBackend | None = None
        self._seed: int | None = None
        self._state: Mapping[str, Any] | None = None  # a checkpoint's state, applied when built

    def __repr__(self) -> str:
        return f"UnbuiltBackend({self.backend_name!r}, model={self.model!r}, built={self.built is not None})"

    def reset(self, seed: int) -> None:
        self._seed = seed
        if self.built is not None:
            self.built.reset(seed)

    def query(self, request: VlmRequest) -> VlmResult:
        if self.built is None:
            self.built = self._build()
            if self._seed is not None:
                self.built.reset(self._seed)
            load = getattr(self.built, "load_state_dict", None)
            if self._state and callable(load):
                load(self._state)
        return self.built.query(request)

    def state_dict(self) -> dict[str, Any]:
        if self.built is None:
            return dict(self._state or {})
        get = getattr(self.built, "state_dict", None)
        return get() if callable(get) else {}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        load = getattr(self.built, "load_state_dict", None)
        if self.built is None:
            self._state = state
        elif callable(load):
            load(state)

    def stats(self) -> Mapping[str, float]:
        return dict(self.built.stats()) if self.built is not None else {}

    def close(self) -> None:
        close = getattr(self.built, "close", None)
        if callable(close):
            close()


def _declared_identity(registry: Registry, spec: VlmSpec) -> tuple[str, str] | None:
    """``(backend_name, model)`` as the plugin declares them without being built, or None.

    The class must declare ``backend_name`` as a string attribute, and ``model`` must come from a
    string ``model`` param (or a class attribute).
    """
    factory = registry.load("vlm_backend", spec.plugin)
    params = registry.validate_params("vlm_backend", spec.plugin, spec.params, path="vlm.params")
    name = getattr(factory, "backend_name", None)
    model = getattr(params, "model", None)
    if model is None:
        model = getattr(factory, "model", None)
    if isinstance(name, str) and isinstance(model, str):
        return name, model
    return None


def build_backend(
    spec: VlmSpec, registry: Registry, ctx: PluginContext, run_dir: str | Path | None = None
) -> VlmBackend | UnbuiltBackend | CachedBackend:
    """Create the spec's VLM backend through the registry, wrapped in the cache it asks for.

    In ``replay`` mode a backend that declares its identity (see :class:`UnbuiltBackend`) is not
    built: the cache never calls it, so replaying a GPT-4o cache needs no API key.
    """
    path = spec.cache.path or (str(Path(run_dir) / "vlm_cache.sqlite") if run_dir else None)
    if spec.cache.mode != "off" and path is None:
        from semx.errors import Problem, SpecError

        raise SpecError([Problem("<spec>", "vlm.cache.path", "needs a path when there is no run folder")])

    def build() -> VlmBackend:
        created: VlmBackend = registry.create("vlm_backend", spec.plugin, spec.params, ctx, path="vlm.params")
        return created

    identity = _declared_identity(registry, spec) if spec.cache.mode == "replay" else None
    backend: VlmBackend | UnbuiltBackend = UnbuiltBackend(*identity, build) if identity else build()
    if spec.cache.mode == "off":
        return backend
    from semx.vlm.cache import CachedBackend

    assert path is not None, "checked above: a cache needs a path"
    return CachedBackend(backend, path=path, mode=spec.cache.mode)
