"""The repository's scripts (``scripts/``, ``benchmarks/``) imported as modules for their tests."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[2]


def load_script(relpath: str, name: str | None = None) -> ModuleType:
    """``ROOT / relpath`` (``"scripts/screen.py"``) as a module, executed once per call."""
    path = ROOT / relpath
    spec = importlib.util.spec_from_file_location(name or f"semx_script_{path.stem}", path)
    assert spec is not None and spec.loader is not None, path
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
