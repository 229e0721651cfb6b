"""A record/replay cache of VLM answers in a SQLite file, wrapping any backend.

The key is ``sha256(backend_name, model, sha256(prompt), sha256(image))``, the image hash
covering its shape, dtype and bytes. Modes:

* ``record``: a hit is served from the file (``cached=True``, no cost); a miss calls the wrapped
  backend and stores its answer when it succeeded (failures are not stored, so a later record
  run asks again);
* ``replay``: a hit is served; a miss fails with ``error="cache_miss"`` and is counted, and the
  wrapped backend is never called, so a replay run makes zero live calls;
* ``off``: every query goes to the wrapped backend.

A replayed GPT-4o run reproduces the recorded answers offline. In ``replay`` mode the wrapped
backend may be an unbuilt stand-in (:func:`semx.vlm.build_backend` builds none when the backend
declares its identity, so replaying needs no API key).

The file is checked when the cache opens: one that is locked past ``timeout_s``, corrupt, not
SQLite, or holds an ``answers`` table of another shape is a :class:`~semx.errors.SemxError`
naming the file. During a run the cache never raises: a failing read is
``VlmResult(ok=False, error="cache")`` counted in ``failures`` and ``cache_errors``; a failing
write keeps the live answer (it was paid for) and is counted in ``store_failures`` and
``cache_errors``; a wrapped backend that raises is ``error="internal"``, counted in ``failures``.

Caching suits stateless backends
(``openai``); a backend with per-episode memory (``scene-oracle``) answers the same image
differently within an episode, and the cache would freeze its first answer.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Mapping

import numpy as np
from pydantic import Field

from semx.config.base import PluginParams
from semx.errors import SemxError
from semx.protocols import PluginContext, VlmBackend, VlmRequest, VlmResult
from semx.vlm.scrub import internal_failure, scrub_result, scrub_secrets

if TYPE_CHECKING:
    from semx.vlm import UnbuiltBackend

_SCHEMA = """
CREATE TABLE IF NOT EXISTS answers (
    key TEXT PRIMARY KEY,
    backend TEXT NOT NULL,
    model TEXT NOT NULL,
    prompt_sha TEXT NOT NULL,
    image_sha TEXT NOT NULL,
    score REAL NOT NULL,
    reason TEXT NOT NULL,
    prompt_tokens INTEGER NOT NULL,
    completion_tokens INTEGER NOT NULL,
    cost_usd REAL NOT NULL,
    latency_s REAL NOT NULL,
    created REAL NOT NULL
)
"""


def image_hash(image: np.ndarray) -> str:
    arr = np.ascontiguousarray(image)
    h = hashlib.sha256()
    h.update(f"{arr.shape}|{arr.dtype.str}|".encode())
    h.update(arr.tobytes())
    return h.hexdigest()


def prompt_hash(prompt: str) -> str:
    return hashlib.sha256(prompt.encode("utf-8")).hexdigest()


def cache_key(backend: str, model: str, prompt_sha: str, image_sha: str) -> str:
    return hashlib.sha256(json.dumps([backend, model, prompt_sha, image_sha]).encode()).hexdigest()


class CachedBackend:
    """A :class:`~semx.protocols.VlmBackend` that serves answers from a SQLite file."""

    class Params(PluginParams):
        path: str = Field("vlm_cache.sqlite", min_length=1, description="SQLite file of the cache.")
        mode: Literal["off", "record", "replay"] = Field("record", description="Cache mode.")

    def __init__(self, backend: VlmBackend | UnbuiltBackend, path: str | Path, mode: str = "record",
                 ctx: PluginContext | None = None, *, timeout_s: float = 30.0):
        if mode not in ("off", "record", "replay"):
            raise SemxError(f"vlm.cache.mode: {mode!r} is not one of off, record, replay")
        self.inner = backend
        self.mode = mode
        self.path = Path(path)
        self.params = self.Params.model_validate({"path": str(path), "mode": mode})
        self.backend_name = backend.backend_name
        self.model = backend.model
        if mode == "replay" and not self.path.exists():
            raise SemxError(f"vlm.cache.path: replay mode needs an existing cache file, {str(self.path)!r} is missing")
        where = f"vlm.cache.path: SQLite cache {str(self.path)!r}"
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise SemxError(f"{where}: cannot create its folder: {err.strerror or err}") from None
        db = None
        try:
            db = sqlite3.connect(str(self.path), timeout=float(timeout_s), check_same_thread=False)
            db.execute("PRAGMA journal_mode=WAL")
            db.execute(_SCHEMA)
            db.commit()
            db.execute("SELECT key, score, reason FROM answers LIMIT 1").fetchall()
            columns = [row[1] for row in db.execute("PRAGMA table_info(answers)")]
        except sqlite3.Error as err:
            if db is not None:
                db.close()
            text = str(err)
            if "locked" in text or "busy" in text:
                hint = f"another process holds it locked (waited {timeout_s:g} s); stop it or use another path"
            elif "not a database" in text or "malformed" in text or "corrupt" in text:
                hint = "the file is corrupt or not a SQLite database; move it away or use another path"
            else:
                hint = "check the path, its permissions and the free disk space"
            raise SemxError(f"{where} cannot be opened: {text}; {hint}") from None
        expected = ["key", "backend", "model", "prompt_sha", "image_sha", "score", "reason", "prompt_tokens",
                    "completion_tokens", "cost_usd", "latency_s", "created"]
        if columns != expected:
            db.close()
            raise SemxError(f"{where}: its `answers` table is not a semx VLM cache (columns "
                            f"{', '.join(columns)}); move it away or use another path")
        self._db = db
        self._lock = threading.Lock()
        self._c = {"queries": 0.0, "hits": 0.0, "misses": 0.0, "replay_misses": 0.0, "live_calls": 0.0,
                   "stored": 0.0, "failures": 0.0, "cache_errors": 0.0, "store_failures": 0.0}
        key_env = getattr(getattr(backend, "params", None), "api_key_env", None)
        self._key_env: list[str] = [key_env] if isinstance(key_env, str) else []

    def __repr__(self) -> str:
        return f"CachedBackend({self.inner!r}, path={str(self.path)!r}, mode={self.mode!r})"

    def reset(self, seed: int) -> None:
        self.inner.reset(seed)

    def close(self) -> None:
        self._db.close()
        close = getattr(self.inner, "close", None)
        if callable(close):
            close()

    def state_dict(self) -> dict[str, Any]:
        """The cache's counters and the wrapped backend's state (when it has one), for checkpoints."""
        inner = getattr(self.inner, "state_dict", None)
        return {"counters": dict(self._c), "inner": inner() if callable(inner) else {}}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        for k, v in dict(state.get("counters", {})).items():
            if k in self._c:
                self._c[k] = float(v)
        load = getattr(self.inner, "load_state_dict", None)
        if callable(load) and state.get("inner"):
            load(state["inner"])

    def key_of(self, request: VlmRequest) -> tuple[str, str, str]:
        psha, isha = prompt_hash(request.prompt), image_hash(request.image)
        return cache_key(self.backend_name, self.model, psha, isha), psha, isha

    def __len__(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM answers").fetchone()[0])

    def stats(self) -> Mapping[str, float]:
        out = dict(self._c)
        out["ok"] = out["queries"] - out["failures"]
        for k, v in self.inner.stats().items():
            out[f"live/{k}"] = float(v)
        return out

    def query(self, request: VlmRequest) -> VlmResult:
        self._c["queries"] += 1
        if self.mode == "off":
            return self._live(request, None)
        try:
            key, psha, isha = self.key_of(request)
            with self._lock:
                row = self._db.execute("SELECT score, reason FROM answers WHERE key = ?", (key,)).fetchone()
        except (sqlite3.Error, ValueError, TypeError) as err:
            self._c["cache_errors"] += 1
            self._c["failures"] += 1
            return VlmResult(ok=False, error="cache", reason=f"cache read failed: {type(err).__name__}: {err}"[:300])
        if row is not None:
            self._c["hits"] += 1
            # a file recorded before replies were scrubbed may still hold a key
            return VlmResult(ok=True, score=float(row[0]), reason=scrub_secrets(str(row[1]), self._key_env),
                             cached=True)
        self._c["misses"] += 1
        if self.mode == "replay":
            self._c["replay_misses"] += 1
            self._c["failures"] += 1
            return VlmResult(ok=False, error="cache_miss", reason="no recorded answer for this image and prompt")
        return self._live(request, (key, psha, isha))

    def _live(self, request: VlmRequest, key: tuple[str, str, str] | None) -> VlmResult:
        try:
            result = self.inner.query(request)
        except Exception as err:  # noqa: BLE001 - a backend that raises is a counted failure
            self._c["live_calls"] += 1
            self._c["failures"] += 1
            return internal_failure(err, self._key_env[0] if self._key_env else None)
        if result.error != "budget":  # refused by the backend's own budget, nothing was sent
            self._c["live_calls"] += 1
        # any backend's reply can echo a key: scrubbed before it is stored or returned
        result = scrub_result(result, self._key_env)
        if not result.ok:
            self._c["failures"] += 1
            return result
        if key is not None and result.score is not None:
            try:
                with self._lock:
                    try:
                        self._db.execute(
                            "INSERT OR REPLACE INTO answers VALUES (?,?,?,?,?,?,?,?,?,?,?,?)",
                            (key[0], self.backend_name, self.model, key[1], key[2], float(result.score),
                             result.reason, int(result.prompt_tokens), int(result.completion_tokens),
                             float(result.cost_usd), float(result.latency_s), time.time()),
                        )
                        self._db.commit()
                    except sqlite3.Error:
                        self._db.rollback()
                        raise
            except sqlite3.Error:
                self._c["cache_errors"] += 1
                self._c["store_failures"] += 1
                return result
            self._c["stored"] += 1
        return result
