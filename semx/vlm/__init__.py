"""VLM backends, the default prompt and the record/replay answer cache."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

from semx.protocols import PluginContext, VlmBackend, VlmRequest, VlmResult

if TYPE_CHECKING:
    from semx.registry import Registry
    from semx.spec import VlmSpec

#: environment variables whose names contain one of these are treated as secrets
_SECRET_WORDS = ("KEY", "TOKEN", "SECRET", "PASSWORD")


def scrub_secrets(text: str, names: Sequence[str] = ()) -> str:
    """``text`` with the values of secret-looking environment variables (and ``names``) as ``***``."""
    for name, value in os.environ.items():
        if len(value) >= 8 and (name in names or any(w in name.upper() for w in _SECRET_WORDS)):
            text = text.replace(value, "***")
    return text


def internal_failure(err: BaseException, key_env: Any = None) -> VlmResult:
    """``VlmResult(ok=False, error="internal")`` for an exception a VLM backend let out.

    ``reason`` keeps the exception type and a short message, with secrets scrubbed.
    """
    names = [key_env] if isinstance(key_env, str) else []
    return VlmResult(ok=False, error="internal", reason=scrub_secrets(f"{type(err).__name__}: {err}", names)[:300])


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


def _declared_identity(registry: "Registry", spec: "VlmSpec") -> tuple[str, str] | None:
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
    spec: "VlmSpec", registry: "Registry", ctx: PluginContext, run_dir: str | Path | None = None
) -> VlmBackend:
    """Create the spec's VLM backend through the registry, wrapped in the cache it asks for.

    In ``replay`` mode a backend that declares its identity (see :class:`UnbuiltBackend`) is not
    built: the cache never calls it, so replaying a GPT-4o cache needs no API key.
    """
    path = spec.cache.path or (str(Path(run_dir) / "vlm_cache.sqlite") if run_dir else None)
    if spec.cache.mode != "off" and path is None:
        from semx.errors import Problem, SpecError

        raise SpecError([Problem("<spec>", "vlm.cache.path", "needs a path when there is no run folder")])

    def build() -> VlmBackend:
        return registry.create("vlm_backend", spec.plugin, spec.params, ctx, path="vlm.params")

    identity = _declared_identity(registry, spec) if spec.cache.mode == "replay" else None
    backend: VlmBackend = UnbuiltBackend(*identity, build) if identity else build()
    if spec.cache.mode == "off":
        return backend
    from semx.vlm.cache import CachedBackend

    return CachedBackend(backend, path=path, mode=spec.cache.mode)
