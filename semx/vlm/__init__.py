"""VLM backends, the default prompt and the record/replay answer cache.

The scrubbing of secrets (:func:`scrub_text`, :func:`scrub_secrets`, ...) lives in
:mod:`semx.vlm.scrub` and is exported here.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping

from semx.protocols import PluginContext, VlmBackend, VlmRequest, VlmResult
# semx.vlm's names (the cache imports them from scrub)
from semx.vlm.scrub import SECRET_FRAGMENT as SECRET_FRAGMENT
from semx.vlm.scrub import env_secrets as env_secrets
from semx.vlm.scrub import internal_failure as internal_failure
from semx.vlm.scrub import scrub_result as scrub_result
from semx.vlm.scrub import scrub_secrets as scrub_secrets
from semx.vlm.scrub import scrub_text as scrub_text

if TYPE_CHECKING:
    from semx.registry import Registry
    from semx.spec import VlmSpec
    from semx.vlm.cache import CachedBackend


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
