"""The SQLite record/replay cache, wrapping the openai backend on a loopback server."""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest

from tests.helpers.chat_server import ChatServer

from semx.errors import SemxError
from semx.protocols import PluginContext, VlmRequest
from semx.registry import Registry, protocol_problems
from semx.spec import VlmSpec
from semx.vlm import build_backend
from semx.vlm.cache import CachedBackend
from semx.vlm.openai_backend import OpenAIBackend


@pytest.fixture(autouse=True)
def _key(monkeypatch):
    monkeypatch.setenv("SEMX_TEST_KEY", "sk-cache-test")


def images(n):
    rng = np.random.default_rng(7)
    return [(rng.random((16, 20, 3)) * 255).astype(np.uint8) for _ in range(n)]


def live(server, **kw):
    return OpenAIBackend(OpenAIBackend.Params(base_url=server.base_url, api_key_env="SEMX_TEST_KEY",
                                              timeout_s=0.2, max_retries=0, **kw), None)


def run(backend, imgs, prompt="p"):
    return [backend.query(VlmRequest(image=im, prompt=prompt)) for im in imgs]


def test_record_then_replay_makes_zero_live_calls(tmp_path):
    path = tmp_path / "cache.sqlite"
    imgs = images(4)
    script = [{"content": f'{{"score": {s}, "reason": "r{i}"}}'} for i, s in enumerate([0.9, -0.5, 0.1, 0.4])]
    with ChatServer(script) as srv:
        rec = CachedBackend(live(srv), path=path, mode="record")
        first = run(rec, imgs)
        assert srv.count == 4 and len(rec) == 4
        again = run(rec, imgs)  # record mode serves hits too
        assert srv.count == 4 and all(r.cached for r in again)
        assert [r.score for r in again] == [r.score for r in first]
        rec.close()
    with ChatServer([{"content": '{"score": -1, "reason": "must not be asked"}'}]) as srv:
        rep = CachedBackend(live(srv), path=path, mode="replay")
        replayed = run(rep, imgs)
        assert srv.count == 0  # zero live calls
        assert [r.score for r in replayed] == [0.9, -0.5, 0.1, 0.4]
        assert [r.reason for r in replayed] == ["r0", "r1", "r2", "r3"]
        assert all(r.ok and r.cached and r.cost_usd == 0 for r in replayed)
        s = rep.stats()
        assert s["hits"] == 4 and s["live_calls"] == 0 and s["live/requests"] == 0


def test_replay_miss_fails_and_is_counted_without_a_call(tmp_path):
    path = tmp_path / "cache.sqlite"
    a, b = images(2)
    with ChatServer([{"content": '{"score": 0.5, "reason": "x"}'}]) as srv:
        CachedBackend(live(srv), path=path, mode="record").query(VlmRequest(a, "p"))
        rep = CachedBackend(live(srv), path=path, mode="replay")
        before = srv.count
        miss_image = rep.query(VlmRequest(b, "p"))
        miss_prompt = rep.query(VlmRequest(a, "another prompt"))
        hit = rep.query(VlmRequest(a, "p"))
        assert srv.count == before
        assert not miss_image.ok and miss_image.error == "cache_miss"
        assert not miss_prompt.ok and miss_prompt.error == "cache_miss"
        assert hit.ok and hit.score == 0.5
        s = rep.stats()
        assert s["replay_misses"] == 2 and s["failures"] == 2 and s["hits"] == 1


def test_key_separates_model_and_failures_are_not_stored(tmp_path):
    path = tmp_path / "cache.sqlite"
    (a,) = images(1)
    with ChatServer([{"content": "not json"}, {"content": '{"score": 0.2, "reason": "y"}'}]) as srv:
        rec = CachedBackend(live(srv), path=path, mode="record")
        assert not rec.query(VlmRequest(a, "p")).ok and len(rec) == 0
        assert rec.query(VlmRequest(a, "p")).score == 0.2 and len(rec) == 1
        other = CachedBackend(live(srv, model="llava"), path=path, mode="record")
        other.query(VlmRequest(a, "p"))
        assert srv.count == 3 and len(other) == 2
    rows = sqlite3.connect(str(path)).execute("SELECT backend, model FROM answers ORDER BY model").fetchall()
    assert rows == [("openai", "gpt-4o"), ("openai", "llava")]


def test_off_mode_passes_through(tmp_path):
    with ChatServer([{"content": '{"score": 0.3, "reason": "z"}'}]) as srv:
        c = CachedBackend(live(srv), path=tmp_path / "c.sqlite", mode="off")
        run(c, images(2) * 2)
        assert srv.count == 4 and len(c) == 0


def test_cached_backend_honours_the_protocol_and_build_backend_wraps(tmp_path):
    reg = Registry()
    spec = VlmSpec(plugin="scene-oracle", cache={"mode": "record", "path": str(tmp_path / "o.sqlite")})
    b = build_backend(spec, reg, PluginContext(seed=1))
    assert isinstance(b, CachedBackend)
    assert protocol_problems("vlm_backend", b) == []
    assert protocol_problems("vlm_backend", CachedBackend) == []
    assert b.backend_name == "scene-oracle" and b.model == b.inner.model
    b.reset(3)
    assert set(b.stats()) >= {"queries", "hits", "misses", "live_calls"}


def test_replay_without_a_file_is_a_clear_error(tmp_path):
    reg = Registry()
    inner = reg.create("vlm_backend", "scene-oracle")
    with pytest.raises(SemxError, match="vlm.cache.path"):
        CachedBackend(inner, path=tmp_path / "missing.sqlite", mode="replay")
    with pytest.raises(SemxError, match="vlm.cache.mode"):
        CachedBackend(inner, path=tmp_path / "x.sqlite", mode="sometimes")


# a cache file that cannot be used ------------------------------------------------------------

def test_a_corrupt_file_is_a_clear_error_naming_it(tmp_path):
    bad = tmp_path / "answers.sqlite"
    bad.write_bytes(b"this is not SQLite at all " * 200)
    inner = Registry().create("vlm_backend", "scene-oracle")
    for mode in ("record", "replay"):
        with pytest.raises(SemxError) as info:
            CachedBackend(inner, path=bad, mode=mode)
        msg = str(info.value)
        assert str(bad) in msg and "vlm.cache.path" in msg and "\n" not in msg
        assert "the file is corrupt or not a SQLite database" in msg


def test_a_foreign_answers_table_is_a_clear_error(tmp_path):
    other = tmp_path / "other.sqlite"
    with sqlite3.connect(str(other)) as con:
        con.execute("CREATE TABLE answers (key TEXT PRIMARY KEY, score REAL, reason TEXT)")
    with pytest.raises(SemxError, match="not a semx VLM cache") as info:
        CachedBackend(Registry().create("vlm_backend", "scene-oracle"), path=other, mode="record")
    assert str(other) in str(info.value)


def test_a_locked_file_at_start_is_a_clear_error(tmp_path):
    path = tmp_path / "locked.sqlite"
    holder = sqlite3.connect(str(path), isolation_level=None)
    holder.execute("CREATE TABLE t (x)")
    holder.execute("BEGIN EXCLUSIVE")
    try:
        with pytest.raises(SemxError, match="locked") as info:
            CachedBackend(Registry().create("vlm_backend", "scene-oracle"), path=path, mode="record", timeout_s=0.1)
        assert str(path) in str(info.value)
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    CachedBackend(Registry().create("vlm_backend", "scene-oracle"), path=path, mode="record").close()


def test_a_write_that_fails_keeps_the_answer_and_is_counted(tmp_path):
    path = tmp_path / "c.sqlite"
    a, b = images(2)
    with ChatServer([{"content": '{"score": 0.4, "reason": "w"}'}]) as srv:
        rec = CachedBackend(live(srv), path=path, mode="record", timeout_s=0.1)
        holder = sqlite3.connect(str(path), isolation_level=None)
        holder.execute("BEGIN IMMEDIATE")  # another writer holds the write lock
        try:
            r = rec.query(VlmRequest(a, "p"))
        finally:
            holder.execute("ROLLBACK")
            holder.close()
        assert r.ok and r.score == 0.4 and not r.cached  # the live answer is not thrown away
        s = rec.stats()
        assert s["store_failures"] == 1 and s["cache_errors"] == 1 and s["stored"] == 0 and s["failures"] == 0
        assert len(rec) == 0
        assert rec.query(VlmRequest(b, "p")).ok and len(rec) == 1  # the cache works again afterwards
        rec.close()


def test_a_failing_read_is_a_counted_failure(tmp_path):
    path = tmp_path / "c.sqlite"
    (a,) = images(1)
    with ChatServer([{"content": '{"score": 0.4, "reason": "w"}'}]) as srv:
        rec = CachedBackend(live(srv), path=path, mode="record")
        with sqlite3.connect(str(path)) as con:
            con.execute("DROP TABLE answers")
        r = rec.query(VlmRequest(a, "p"))
        assert not r.ok and r.error == "cache" and srv.count == 0
        s = rec.stats()
        assert s["cache_errors"] == 1 and s["failures"] == 1 and s["ok"] == 0
        rec.close()


def test_replay_builds_no_backend_and_needs_no_key(tmp_path, monkeypatch):
    path = tmp_path / "c.sqlite"
    imgs = images(2)
    with ChatServer([{"content": '{"score": 0.8, "reason": "a"}'}, {"content": '{"score": -0.3, "reason": "b"}'}]) as srv:
        params = {"base_url": srv.base_url, "api_key_env": "SEMX_TEST_KEY", "max_retries": 0}
        rec = build_backend(VlmSpec(plugin="openai", params=params, cache={"mode": "record", "path": str(path)}),
                            Registry(), PluginContext(seed=1))
        first = run(rec, imgs)
        rec.close()
        monkeypatch.delenv("SEMX_TEST_KEY")
        rep = build_backend(VlmSpec(plugin="openai", params=params, cache={"mode": "replay", "path": str(path)}),
                            Registry(), PluginContext(seed=1))
        again = run(rep, imgs)
        assert srv.count == 2 and [r.score for r in again] == [r.score for r in first] == [0.8, -0.3]
        assert rep.backend_name == "openai" and rep.model == "gpt-4o" and rep.inner.built is None
        assert protocol_problems("vlm_backend", rep) == []
        rep.close()


# --------------------------------------------------------------------------------------------
# Secrets in replies, and what counts as a live call (issue 13)
# --------------------------------------------------------------------------------------------


def test_a_key_echoed_in_a_good_reply_never_reaches_the_file(tmp_path, monkeypatch):
    import json

    key = "sk-M0123456789abcdef1e5b"
    monkeypatch.setenv("SEMX_TEST_KEY", key)
    reasons = [f"key {key}", "masked sk-M****1e5b", f"tail {key[-10:]}"]
    path = tmp_path / "cache.sqlite"
    with ChatServer([{"content": json.dumps({"score": 0.2, "reason": r})} for r in reasons]) as srv:
        cache = CachedBackend(live(srv), path, mode="record")
        results = run(cache, images(3))
        cache.close()
    assert all(r.ok and "***" in r.reason for r in results)
    raw = path.read_bytes() + b"".join(p.read_bytes() for p in tmp_path.glob("cache.sqlite*"))
    for secret in (key, "sk-M****1e5b", key[-10:], key[:10]):
        assert secret.encode() not in raw
        assert all(secret not in r.reason for r in results)


def test_a_third_party_backend_is_scrubbed_by_the_cache(tmp_path, monkeypatch):
    from semx.protocols import VlmResult

    monkeypatch.setenv("OTHER_API_TOKEN", "tok-abcdefghijklmnop")

    class Chatty:
        backend_name, model = "chatty", "m"

        def reset(self, seed):
            pass

        def query(self, request):
            return VlmResult(ok=True, score=0.1, reason="I saw tok-abcdefghijklmnop on a note")

        def stats(self):
            return {}

    cache = CachedBackend(Chatty(), tmp_path / "c.sqlite", mode="record")
    first, again = run(cache, images(1) * 2)
    assert first.reason == again.reason == "I saw *** on a note" and again.cached
    row = sqlite3.connect(tmp_path / "c.sqlite").execute("SELECT reason FROM answers").fetchone()
    assert row == ("I saw *** on a note",)


def test_calls_refused_by_the_budget_are_not_live(tmp_path):
    with ChatServer([{"content": '{"score": 0.1, "reason": "x"}'}]) as srv:
        cache = CachedBackend(live(srv, max_queries=2), tmp_path / "c.sqlite", mode="record")
        results = run(cache, images(5))
        s = cache.stats()
        assert [r.ok for r in results] == [True, True, False, False, False]
        assert srv.count == 2
        assert s["live_calls"] == 2 and s["live/failures_budget"] == 3 and s["failures"] == 3
        cache.close()
