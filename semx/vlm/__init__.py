"""VLM backends, the default prompt and the record/replay answer cache."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from semx.protocols import PluginContext, VlmBackend

if TYPE_CHECKING:
    from semx.registry import Registry
    from semx.spec import VlmSpec


def build_backend(
    spec: "VlmSpec", registry: "Registry", ctx: PluginContext, run_dir: str | Path | None = None
) -> VlmBackend:
    """Create the spec's VLM backend through the registry, wrapped in the cache it asks for."""
    backend = registry.create("vlm_backend", spec.plugin, spec.params, ctx, path="vlm.params")
    if spec.cache.mode == "off":
        return backend
    from semx.vlm.cache import CachedBackend

    path = spec.cache.path or (str(Path(run_dir) / "vlm_cache.sqlite") if run_dir else None)
    if path is None:
        from semx.errors import SpecError, Problem

        raise SpecError([Problem("<spec>", "vlm.cache.path", "needs a path when there is no run folder")])
    return CachedBackend(backend, path=path, mode=spec.cache.mode)
