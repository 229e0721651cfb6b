"""ExploreEnv's VLM-Query action against a real Chat Completions server on 127.0.0.1.

The env is built from a run spec on the test-boxes scene with the ``semantic`` layer weighted and
the ``openai`` backend pointed at the loopback server; every server behaviour must come out of
``env.step`` as a score or a counted failure, with the retries the spec asks for.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

from tests.helpers.chat_server import ChatServer

from pydantic import BaseModel, ConfigDict

from semx.env import ExploreEnv
from semx.errors import PluginError
from semx.protocols import Action, VlmResult
from semx.registry import Registry
from tests.helpers.specs import boxes_scene, tiny_env

KEY = "sk-env-SECRET-9f8e7d6c5b4a"
KEY_ENV = "SEMX_ENV_TEST_KEY"
WEIGHT = 2.0
MAX_RETRIES = 2


@pytest.fixture(autouse=True)
def _key(monkeypatch):
    monkeypatch.setenv(KEY_ENV, KEY)


def reply(score, reason="r"):
    return {"content": f'{{"score": {score}, "reason": "{reason}"}}'}


def spec(base_url, *, cache=None, penalty=0.0, **params):
    p = dict(base_url=base_url, api_key_env=KEY_ENV, timeout_s=0.15, max_retries=MAX_RETRIES,
             backoff_s=0.01, backoff_max_s=0.02)
    p.update(params)
    vlm = {"plugin": "openai", "params": p}
    if cache is not None:
        vlm["cache"] = cache
    return {
        "seed": 3,
        "scene": boxes_scene(renderer=None),
        "env": tiny_env(max_steps=50, renderer="tiny"),
        # every query here is scored on its own (turning on the spot between queries): repeats pay
        "reward": {"layers": [{"name": "semantic", "params": {"consecutive_penalty": penalty, "repeats": "pay"}}]},
        "vlm": vlm,
        "curriculum": [{"name": "only", "weights": {"semantic": WEIGHT}, "steps": 100}],
    }


def act(a: int) -> np.ndarray:
    v = np.full(4, -1.0, dtype=np.float32)
    v[a] = 1.0
    return v


def query(env):
    """One VLM-Query step; checks that it returned normally and did not move the agent."""
    before = env.scene.pose
    obs_before = env._obs(env.last_frame)
    obs, reward, term, trunc, info = env.step(act(Action.QUERY))
    assert info["action"] == Action.QUERY and info["vlm_queried"]
    assert env.scene.pose == before and info["pose"] == (before.x, before.y, before.yaw)
    assert not info["collided"] and not term
    np.testing.assert_array_equal(obs, obs_before)
    assert isinstance(info["vlm"], VlmResult)
    assert reward == pytest.approx(WEIGHT * info["reward_terms"]["semantic"])
    return info


def secret_free(*things):
    for thing in things:
        assert KEY not in repr(thing)


def files_free(root: Path):
    files = [f for f in root.rglob("*") if f.is_file()]
    for f in files:
        assert KEY.encode() not in f.read_bytes(), f
    return files


@pytest.mark.parametrize(
    "script, score, level, requests",
    [
        ([reply(0.6)], 0.6, 1.0, 1),
        ([reply(0.1)], 0.1, 0.0, 1),
        ([reply(-0.5)], -0.5, -1.0, 1),
        ([{"status": 429, "headers": {"retry-after": "0.05"}, "json": {"error": {"message": "slow down"}}},
          reply(0.45)], 0.45, 1.0, 2),
        ([{"status": 500, "json": {}}, {"status": 503, "json": {}}, reply(-0.9)], -0.9, -1.0, 3),
    ],
    ids=["good-high", "good-middle", "good-low", "429-then-ok", "5xx-then-ok"],
)
def test_query_scores_are_discretised_into_the_semantic_term(tmp_path, script, score, level, requests):
    with ChatServer(script) as srv:
        env = ExploreEnv(spec(srv.base_url), run_dir=str(tmp_path))
        env.reset(seed=0)
        info = query(env)
        r = info["vlm"]
        assert r.ok and r.score == pytest.approx(score) and r.retries == requests - 1
        assert info["reward_terms"]["semantic"] == level
        assert info["reward_metrics"]["semantic/failed"] == 0.0
        assert srv.count == requests
        s = env.vlm.stats()
        assert s["requests"] == requests and s["retries"] == requests - 1 and s["failures"] == 0
        assert srv.requests[0]["headers"]["authorization"] == f"Bearer {KEY}"
        secret_free(info, env.vlm, s, env)
        env.close()
        files_free(tmp_path)


@pytest.mark.parametrize(
    "step, error, requests",
    [
        ({"status": 429, "headers": {"retry-after": "0.02"}, "json": {"error": {"message": "slow down"}}},
         "http_429", 1 + MAX_RETRIES),
        ({"status": 500, "json": {"error": {"message": "boom"}}}, "http_500", 1 + MAX_RETRIES),
        ({"delay": 0.4, **reply(0.9)}, "timeout", 1 + MAX_RETRIES),
        ({"content": "Sure! This room looks worth exploring."}, "malformed", 1),
        (reply(1.7), "range", 1),
        ({"content": None, "refusal": "I can't help with that."}, "refusal", 1),
        ({"status": 401, "json": {"error": {"message": f"Incorrect API key provided: {KEY}"}}}, "http_401", 1),
        ({"body": b"<html>not chat completions</html>"}, None, 1),
    ],
    ids=["429", "500", "timeout", "non-json", "out-of-range", "refusal", "401-echoing-key", "not-chat"],
)
def test_failed_query_is_a_counted_zero_never_an_exception(tmp_path, step, error, requests):
    with ChatServer([step]) as srv:
        env = ExploreEnv(spec(srv.base_url), run_dir=str(tmp_path))
        env.reset(seed=0)
        info = query(env)
        r = info["vlm"]
        assert not r.ok and r.score is None
        if error is not None:
            assert r.error == error
        assert r.retries == requests - 1
        assert info["reward_terms"]["semantic"] == 0.0
        assert info["reward_metrics"]["semantic/failed"] == 1.0
        assert srv.count == requests  # exactly 1 + max_retries where retried, 1 where not
        s = env.vlm.stats()
        assert s["failures"] == 1 and s["ok"] == 0 and s["requests"] == requests
        assert s["retries"] == requests - 1
        assert s[f"failures_{r.error}"] == 1
        secret_free(info, env.vlm, s, env)
        # the episode goes on: a movement step after the failure is scored 0 by the layer
        _, _, _, _, info2 = env.step(act(Action.ROTATE_LEFT))
        assert info2["reward_terms"]["semantic"] == 0.0 and not info2["vlm_queried"]
        env.close()
        files_free(tmp_path)


def test_unreachable_server_is_a_counted_connection_failure(tmp_path):
    with ChatServer() as srv:
        url = srv.base_url
    env = ExploreEnv(spec(url, max_retries=1), run_dir=str(tmp_path))  # the port is closed now
    env.reset(seed=0)
    info = query(env)
    assert not info["vlm"].ok and info["vlm"].error == "connection" and info["vlm"].retries == 1
    assert info["reward_terms"]["semantic"] == 0.0
    assert env.vlm.stats()["requests"] == 2
    env.close()


def _episode(env, seed=0, queries=4):
    """Query, turn, query, turn...: ``queries`` different views, their VLM results and terms."""
    env.reset(seed=seed)
    results, terms = [], []
    for i in range(queries):
        info = query(env)
        results.append(info["vlm"])
        terms.append(info["reward_terms"]["semantic"])
        env.step(act(Action.ROTATE_LEFT))
    return results, terms


def test_record_then_replay_through_the_env_makes_zero_requests(tmp_path):
    db = tmp_path / "cache" / "vlm.sqlite"
    script = [reply(s, f"view {i}") for i, s in enumerate([0.8, -0.6, 0.0, 0.35])]
    with ChatServer(script) as srv:
        env = ExploreEnv(spec(srv.base_url, cache={"mode": "record", "path": str(db)}), run_dir=str(tmp_path / "a"))
        recorded, rec_terms = _episode(env)
        assert srv.count == 4 and all(r.ok and not r.cached for r in recorded)
        assert rec_terms == [1.0, -1.0, 0.0, 1.0]
        s = env.vlm.stats()
        assert s["stored"] == 4 and s["live_calls"] == 4 and s["live/requests"] == 4
        secret_free(env.vlm, s)
        env.close()
    with sqlite3.connect(str(db)) as con:
        assert con.execute("SELECT COUNT(*) FROM answers").fetchone()[0] == 4

    with ChatServer([reply(-1.0, "must not be asked")]) as srv:
        spec_replay = spec(srv.base_url, cache={"mode": "replay", "path": str(db)})
        env = ExploreEnv(spec_replay, run_dir=str(tmp_path / "b"))
        replayed, rep_terms = _episode(env)
        assert srv.count == 0  # zero requests reach the server
        assert rep_terms == rec_terms
        assert [r.score for r in replayed] == [r.score for r in recorded]
        assert all(r.ok and r.cached for r in replayed)
        # a view that was never recorded: a counted miss, a zero term, still no request
        env.step(act(Action.MOVE_FORWARD))
        env.step(act(Action.ROTATE_RIGHT))
        info = query(env)
        assert not info["vlm"].ok and info["vlm"].error == "cache_miss"
        assert info["reward_terms"]["semantic"] == 0.0 and info["reward_metrics"]["semantic/failed"] == 1.0
        s = env.vlm.stats()
        assert s["hits"] == 4 and s["replay_misses"] == 1 and s["failures"] == 1
        assert s["live_calls"] == 0 and not any(k.startswith("live/") for k in s)  # no live backend built
        assert srv.count == 0
        env.close()
    written = files_free(tmp_path)
    assert db in written


def test_same_seed_replays_to_the_same_terms_as_recorded(tmp_path):
    """Two record-mode envs on one cache: the second asks nothing, its rewards are identical."""
    db = tmp_path / "vlm.sqlite"
    with ChatServer([reply(0.5), reply(-0.7), reply(0.2)]) as srv:
        first = ExploreEnv(spec(srv.base_url, cache={"mode": "record", "path": str(db)}))
        r1, t1 = _episode(first, seed=11, queries=3)
        first.close()
        n = srv.count
        second = ExploreEnv(spec(srv.base_url, cache={"mode": "record", "path": str(db)}))
        r2, t2 = _episode(second, seed=11, queries=3)
        assert srv.count == n == 3 and t1 == t2 and all(r.cached for r in r2)
        second.close()


def test_budget_stops_requests_and_counts_failures(tmp_path):
    with ChatServer([reply(0.9)]) as srv:
        env = ExploreEnv(spec(srv.base_url, max_queries=2), run_dir=str(tmp_path))
        results, terms = _episode(env, queries=5)
        assert srv.count == 2  # nothing reaches the server once the budget is spent
        assert [r.ok for r in results] == [True, True, False, False, False]
        assert [r.error for r in results[2:]] == ["budget"] * 3
        assert terms == [1.0, 1.0, 0.0, 0.0, 0.0]
        s = env.vlm.stats()
        assert s["queries"] == 5 and s["live_queries"] == 2 and s["failures_budget"] == 3
        # the budget is per run: a new episode does not refill it
        env.reset(seed=1)
        assert query(env)["vlm"].error == "budget" and srv.count == 2
        env.close()


def test_usd_budget_stops_requests(tmp_path):
    # 1000 prompt + 20 completion tokens at gpt-4o prices: 0.0027 USD a query
    with ChatServer([reply(0.9)]) as srv:
        env = ExploreEnv(spec(srv.base_url, max_usd=0.005), run_dir=str(tmp_path))
        results, _ = _episode(env, queries=4)
        assert srv.count == 2 and [r.ok for r in results] == [True, True, False, False]
        assert env.vlm.stats()["cost_usd"] == pytest.approx(2 * 0.0027)
        env.close()


def test_consecutive_queries_pay_the_penalty_through_the_env(tmp_path):
    with ChatServer([reply(0.1)]) as srv:
        env = ExploreEnv(spec(srv.base_url, penalty=0.5), run_dir=str(tmp_path))
        env.reset(seed=0)
        terms = [query(env)["reward_terms"]["semantic"] for _ in range(3)]
        assert terms == [0.0, -0.5, -0.5]
        env.close()


def test_a_missing_api_key_fails_at_construction_not_in_step(monkeypatch):
    from semx.errors import PluginError

    monkeypatch.delenv(KEY_ENV)
    with ChatServer() as srv:
        with pytest.raises(PluginError, match=KEY_ENV):
            ExploreEnv(spec(srv.base_url))
        # a later phase that weights the semantic layer is enough to need the key up front
        later = spec(srv.base_url)
        later["curriculum"] = [{"name": "a", "weights": {}, "steps": 10},
                               {"name": "b", "weights": {"semantic": 1.0}, "steps": 10}]
        with pytest.raises(PluginError, match=KEY_ENV):
            ExploreEnv(later)
        # never weighted: the backend is not built and no key is needed
        unused = spec(srv.base_url)
        unused["curriculum"] = [{"name": "a", "weights": {}, "steps": 10}]
        env = ExploreEnv(unused)
        env.reset(seed=0)
        _, _, _, _, info = env.step(act(Action.QUERY))
        assert env.vlm is None and not info["vlm_queried"] and srv.count == 0
        with pytest.raises(PluginError, match=KEY_ENV):  # switching it on builds it there
            env.set_phase({"semantic": 1.0})
        monkeypatch.setenv(KEY_ENV, KEY)
        env.set_phase({"semantic": WEIGHT})
        assert env.vlm is not None
        assert query(env)["vlm"].ok and srv.count == 1
        env.close()


def test_a_replay_cache_that_is_missing_fails_at_construction(tmp_path):
    from semx.errors import SemxError

    with ChatServer() as srv:
        with pytest.raises(SemxError, match="replay mode needs an existing cache file"):
            ExploreEnv(spec(srv.base_url, cache={"mode": "replay", "path": str(tmp_path / "none.sqlite")}))
        assert srv.count == 0


def test_replay_needs_no_api_key(tmp_path, monkeypatch):
    """Record with the key set, then replay with the key variable unset: same terms, no request."""
    db = tmp_path / "vlm.sqlite"
    with ChatServer([reply(s) for s in (0.7, -0.4, 0.05)]) as srv:
        env = ExploreEnv(spec(srv.base_url, cache={"mode": "record", "path": str(db)}))
        recorded, rec_terms = _episode(env, seed=5, queries=3)
        env.close()
        assert srv.count == 3
    monkeypatch.delenv(KEY_ENV)
    with ChatServer([reply(-1.0, "must not be asked")]) as srv:
        env = ExploreEnv(spec(srv.base_url, cache={"mode": "replay", "path": str(db)}))
        replayed, rep_terms = _episode(env, seed=5, queries=3)
        assert srv.count == 0
        assert rep_terms == rec_terms == [1.0, -1.0, 0.0]
        assert [r.score for r in replayed] == [r.score for r in recorded] and all(r.cached for r in replayed)
        assert env.vlm.inner.built is None
        env.close()
    # record mode still needs the key at construction
    with ChatServer() as srv, pytest.raises(PluginError, match=KEY_ENV):
        ExploreEnv(spec(srv.base_url, cache={"mode": "record", "path": str(db)}))


# a VLM backend, a detector or the cache that raises inside env.step ------------------------

class _Boom(RuntimeError):
    pass


class _RaisingBackend:
    """A VLM backend plugin with a bug: query() raises, its message carrying the API key."""

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")
        api_key_env: str = KEY_ENV

    backend_name = "raising"
    model = "m"

    def __init__(self, params, ctx):
        self.calls = 0

    def reset(self, seed):
        pass

    def query(self, request):
        self.calls += 1
        raise _Boom(f"unexpected state, key {KEY} in a message")

    def stats(self):
        return {"calls": float(self.calls)}


class _RaisingDetector:
    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")

    def __init__(self, params, ctx):
        pass

    def set_vocabulary(self, classes):
        pass

    def reset(self, seed):
        pass

    def detect(self, frame):
        raise ZeroDivisionError("division by zero in the box decoder")


def _plugin_spec(cache=None, **top):
    data = spec("http://127.0.0.1:9/v1", cache=cache)
    data["vlm"] = {"plugin": "raising", "cache": cache or {"mode": "off"}}
    data.update(top)
    return data


@pytest.mark.parametrize("cache", ["off", "record"])
def test_a_vlm_backend_that_raises_is_an_internal_failure_not_an_exception(tmp_path, cache):
    reg = Registry()
    reg.register("vlm_backend", "raising", _RaisingBackend)
    env = ExploreEnv(_plugin_spec({"mode": cache, "path": str(tmp_path / "c.sqlite")}), registry=reg)
    env.reset(seed=0)
    for n in (1, 2):
        info = query(env)
        r = info["vlm"]
        assert not r.ok and r.score is None and r.error == "internal"
        assert r.reason.startswith("_Boom: unexpected state") and KEY not in r.reason
        assert info["reward_terms"]["semantic"] == 0.0 and info["reward_metrics"]["semantic/failed"] == 1.0
    if cache == "off":
        assert env.vlm_internal_errors == 2  # counted by the env: the backend itself counted nothing
    else:
        assert env.vlm.stats()["failures"] == 2 and env.vlm.stats()["live/calls"] == 2
    secret_free(info, env.vlm.stats())
    env.close()


def test_a_detector_that_raises_is_a_plugin_error_naming_it():
    reg = Registry()
    reg.register("detector", "raising-det", _RaisingDetector)
    data = spec("http://127.0.0.1:9/v1")
    data["vlm"] = {"plugin": "scene-oracle"}
    data["detector"] = {"plugin": "raising-det"}
    data["reward"] = {"layers": [{"name": "objects"}]}
    data["curriculum"] = [{"name": "only", "weights": {"objects": 1.0}, "steps": 10}]
    env = ExploreEnv(data, registry=reg)
    env.reset(seed=0)
    with pytest.raises(PluginError) as info:
        env.step(act(Action.ROTATE_LEFT))
    err = info.value
    assert err.kind == "detector" and err.name == "raising-det"
    assert str(err).count("\n") == 0 and "raising-det" in str(err) and "detect()" in str(err)
    assert "ZeroDivisionError: division by zero in the box decoder" in str(err)
    assert isinstance(err.__cause__, ZeroDivisionError)
    env.close()


def test_a_cache_whose_table_went_away_is_a_counted_failure(tmp_path):
    db = tmp_path / "c.sqlite"
    with ChatServer([reply(0.6)]) as srv:
        env = ExploreEnv(spec(srv.base_url, cache={"mode": "record", "path": str(db)}))
        env.reset(seed=0)
        assert query(env)["vlm"].ok
        with sqlite3.connect(str(db)) as con:
            con.execute("DROP TABLE answers")
        env.step(act(Action.ROTATE_LEFT))
        info = query(env)
        assert not info["vlm"].ok and info["vlm"].error == "cache" and "no such table" in info["vlm"].reason
        assert info["reward_terms"]["semantic"] == 0.0
        s = env.vlm.stats()
        assert s["cache_errors"] == 1 and s["failures"] == 1 and srv.count == 1
        env.close()
