"""The openai backend against a real Chat Completions server on 127.0.0.1."""

from __future__ import annotations

import base64
import time

import cv2
import numpy as np
import pytest

from tests.helpers.chat_server import ChatServer

from semx.errors import PluginError
from semx.protocols import VlmRequest
from semx.registry import Registry
from semx.vlm.openai_backend import OpenAIBackend, ReplyError, budget_share, parse_reply
from semx.vlm.prompt import DEFAULT_PROMPT

KEY = "sk-test-SECRET-0123456789"
GOOD = '{"score": 0.6, "reason": "a doorway ahead"}'


@pytest.fixture(autouse=True)
def _key(monkeypatch):
    monkeypatch.setenv("SEMX_TEST_KEY", KEY)


def image(seed=0, h=24, w=32):
    return (np.random.default_rng(seed).random((h, w, 3)) * 255).astype(np.uint8)


def backend(server, **kw) -> OpenAIBackend:
    params = dict(base_url=server.base_url, api_key_env="SEMX_TEST_KEY", timeout_s=0.2,
                  max_retries=2, backoff_s=0.01, backoff_max_s=0.05)
    params.update(kw)
    return OpenAIBackend(OpenAIBackend.Params(**params), None)


def ask(b, seed=0, prompt=DEFAULT_PROMPT):
    return b.query(VlmRequest(image=image(seed), prompt=prompt))


def test_good_reply_scores_and_counts_tokens_and_cost():
    with ChatServer([{"content": GOOD, "prompt_tokens": 1200, "completion_tokens": 30}]) as srv:
        b = backend(srv)
        r = ask(b)
        assert r.ok and r.score == pytest.approx(0.6) and r.reason == "a doorway ahead"
        assert (r.prompt_tokens, r.completion_tokens, r.retries) == (1200, 30, 0)
        assert r.cost_usd == pytest.approx(1200 * 2.5e-6 + 30 * 10e-6)
        assert srv.count == 1
        req = srv.requests[0]
        assert req["path"] == "/v1/chat/completions"
        assert req["headers"]["authorization"] == f"Bearer {KEY}"
        body = req["body"]
        assert body["model"] == "gpt-4o"
        text, img = body["messages"][0]["content"]
        assert text == {"type": "text", "text": DEFAULT_PROMPT}
        url = img["image_url"]["url"]
        assert url.startswith("data:image/png;base64,")
        decoded = cv2.imdecode(np.frombuffer(base64.b64decode(url.split(",", 1)[1]), np.uint8), cv2.IMREAD_COLOR)
        assert np.array_equal(decoded[..., ::-1], image(0))  # lossless PNG, RGB order kept
        s = b.stats()
        assert s["queries"] == 1 and s["ok"] == 1 and s["failures"] == 0 and s["requests"] == 1
        assert s["cost_usd"] == pytest.approx(r.cost_usd) and s["latency_mean_s"] > 0


def test_jpeg_and_custom_prompt_and_fenced_json():
    fenced = '```json\n{"score": -0.4, "reason": "a wall"}\n```'
    with ChatServer([{"content": fenced}]) as srv:
        b = backend(srv, image_format="jpeg", image_detail="low", model="llava")
        r = ask(b, prompt="Rate it.")
        assert r.ok and r.score == pytest.approx(-0.4)
        body = srv.requests[0]["body"]
        assert body["model"] == "llava"
        assert body["messages"][0]["content"][0]["text"] == "Rate it."
        assert body["messages"][0]["content"][1]["image_url"]["url"].startswith("data:image/jpeg;base64,")
        assert body["messages"][0]["content"][1]["image_url"]["detail"] == "low"


def test_429_with_retry_after_is_waited_then_retried():
    script = [{"status": 429, "headers": {"retry-after": "0.25"}, "json": {"error": {"message": "slow down"}}},
              {"content": GOOD}]
    with ChatServer(script) as srv:
        b = backend(srv)
        t0 = time.monotonic()
        r = ask(b)
        assert r.ok and r.retries == 1
        assert srv.count == 2
        assert b.last_retry_waits == [pytest.approx(0.25)]
        assert time.monotonic() - t0 >= 0.25
        assert b.stats()["retries"] == 1


def test_retry_after_can_be_ignored_and_is_capped():
    script = [{"status": 429, "headers": {"retry-after": "100"}, "json": {}}, {"content": GOOD}]
    with ChatServer(script) as srv:
        b = backend(srv, max_retry_after_s=0.05)
        assert ask(b).ok and b.last_retry_waits == [pytest.approx(0.05)]
    with ChatServer(script) as srv:
        b = backend(srv, respect_retry_after=False, backoff_s=0.02)
        assert ask(b).ok and b.last_retry_waits == [pytest.approx(0.02)]


@pytest.mark.parametrize("retries", [0, 2])
def test_500_is_retried_exactly_max_retries_times(retries):
    with ChatServer([{"status": 500, "json": {"error": {"message": "boom"}}}]) as srv:
        b = backend(srv, max_retries=retries, backoff_s=0.01, backoff_multiplier=2.0)
        r = ask(b)
        assert not r.ok and r.score is None and r.error == "http_500" and r.retries == retries
        assert srv.count == retries + 1
        assert b.last_retry_waits == pytest.approx([0.01 * 2 ** i for i in range(retries)])
        s = b.stats()
        assert s["failures"] == 1 and s["failures_http_500"] == 1 and s["requests"] == retries + 1


def test_5xx_then_success_recovers():
    with ChatServer([{"status": 503, "json": {}}, {"status": 502, "json": {}}, {"content": GOOD}]) as srv:
        r = ask(backend(srv, max_retries=3))
        assert r.ok and r.retries == 2 and srv.count == 3


def test_reply_slower_than_timeout_is_a_retried_timeout():
    with ChatServer([{"content": GOOD, "delay": 0.6}]) as srv:
        b = backend(srv, timeout_s=0.2, max_retries=1)
        t0 = time.monotonic()
        r = ask(b)
        assert not r.ok and r.error == "timeout" and r.retries == 1
        assert srv.count == 2
        assert time.monotonic() - t0 < 1.5
        assert b.stats()["failures_timeout"] == 1


@pytest.mark.parametrize(
    "step, error",
    [
        ({"content": "This looks like a nice kitchen, I would explore it."}, "malformed"),
        ({"content": '{"reason": "no score"}'}, "malformed"),
        ({"content": '{"score": "0.5", "reason": "a string"}'}, "malformed"),
        ({"content": '{"score": 1.7, "reason": "too keen"}'}, "range"),
        ({"content": '{"score": -3, "reason": "too low"}'}, "range"),
        ({"content": None, "refusal": "I can't help with that."}, "refusal"),
        ({"content": ""}, "empty"),
        ({"status": 400, "json": {"error": {"message": "bad image"}}}, "http_400"),
        ({"body": b"<html>not chat completions</html>"}, None),
    ],
)
def test_bad_replies_are_counted_failures_and_not_retried(step, error):
    with ChatServer([step]) as srv:
        b = backend(srv, max_retries=3)
        r = ask(b)
        assert not r.ok and r.score is None
        if error:
            assert r.error == error
        assert srv.count == 1  # a reply was received: retrying would not change it
        assert b.stats()["failures"] == 1 and b.stats()["queries"] == 1


def test_unreachable_server_is_a_counted_failure():
    with ChatServer() as srv:
        url = srv.base_url
    b = OpenAIBackend(OpenAIBackend.Params(base_url=url, api_key_env="SEMX_TEST_KEY", timeout_s=0.2,
                                           max_retries=1, backoff_s=0.01), None)
    r = ask(b)
    assert not r.ok and r.error in ("connection", "timeout") and r.retries == 1


def test_query_budget_stops_requests_reaching_the_server():
    with ChatServer([{"content": GOOD}]) as srv:
        b = backend(srv, max_queries=2)
        results = [ask(b, seed=i) for i in range(5)]
        assert [r.ok for r in results] == [True, True, False, False, False]
        assert all(r.error == "budget" for r in results[2:])
        assert srv.count == 2
        s = b.stats()
        assert s["failures_budget"] == 3 and s["requests"] == 2 and s["queries"] == 5


def test_env_workers_split_the_budget_so_the_run_never_spends_more():
    """Worker i of 3 with max_queries 5 may send 2, 2, 1 queries; max_usd is split in thirds."""
    from semx.protocols import PluginContext

    with ChatServer([{"content": GOOD}]) as srv:
        params = OpenAIBackend.Params(base_url=srv.base_url, api_key_env="SEMX_TEST_KEY", timeout_s=0.2,
                                      max_retries=0, max_queries=5)
        sent = []
        for i in range(3):
            b = OpenAIBackend(params, PluginContext(extras={"budget_share": (i, 3)}))
            results = [ask(b, seed=k) for k in range(4)]
            sent.append(sum(r.ok for r in results))
            refused = [r for r in results if not r.ok]
            assert all(r.error == "budget" and f"env worker {i}'s share of 3" in r.reason for r in refused)
        assert sent == [2, 2, 1] and srv.count == 5
    assert budget_share(None, 0.9, (2, 3)) == (None, pytest.approx(0.3), " (env worker 2's share of 3)")
    assert budget_share(7, None, None) == (7, None, "") and budget_share(7, 1.0, (0, 1)) == (7, 1.0, "")


def test_usd_budget_stops_requests_reaching_the_server():
    # 100k prompt tokens at $2.5/M = $0.25 per query; a $0.4 budget allows two.
    with ChatServer([{"content": GOOD, "prompt_tokens": 100_000, "completion_tokens": 0}]) as srv:
        b = backend(srv, max_usd=0.4)
        results = [ask(b, seed=i) for i in range(4)]
        assert [r.ok for r in results] == [True, True, False, False]
        assert srv.count == 2 and b.stats()["cost_usd"] == pytest.approx(0.5)


def test_api_key_is_never_written_anywhere():
    # A hostile server echoes the key back in its error message.
    with ChatServer([{"status": 401, "json": {"error": {"message": f"bad key {KEY}"}}}]) as srv:
        b = backend(srv)
        r = ask(b)
        assert not r.ok and r.error == "http_401"
        texts = [repr(b), str(b.stats()), repr(r), repr(b.params), str(b.params.model_dump())]
        assert all(KEY not in t for t in texts)
        assert "***" in r.reason


def test_missing_key_env_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("SEMX_NO_SUCH_KEY", raising=False)
    with pytest.raises(PluginError, match="api_key_env.*SEMX_NO_SUCH_KEY"):
        OpenAIBackend(OpenAIBackend.Params(api_key_env="SEMX_NO_SUCH_KEY"), None)
    OpenAIBackend(OpenAIBackend.Params(api_key_env=None, base_url="http://127.0.0.1:9/v1"), None)


def test_registry_builds_it_and_checks_params():
    from semx.errors import SpecError

    reg = Registry()
    b = reg.create("vlm_backend", "openai", {"api_key_env": "SEMX_TEST_KEY", "base_url": "http://127.0.0.1:9/v1"})
    assert b.backend_name == "openai" and b.model == "gpt-4o"
    with pytest.raises(SpecError, match="timeout_s"):
        reg.create("vlm_backend", "openai", {"api_key_env": "SEMX_TEST_KEY", "timeout_s": -1})
    with pytest.raises(SpecError, match="nope"):
        reg.create("vlm_backend", "openai", {"nope": 1})


def test_parse_reply_unit():
    assert parse_reply(' {"score": 1, "reason": "r"} ') == (1.0, "r")
    assert parse_reply('```\n{"score": -1.0}\n```') == (-1.0, "")
    for bad in ['{"score": NaN}', '[0.5]', '{"score": true}', "0.5"]:
        with pytest.raises(ReplyError):
            parse_reply(bad)


# --------------------------------------------------------------------------------------------
# A key echoed in a successful reply (issue 13)
# --------------------------------------------------------------------------------------------


def masked(key):
    return f"{key[:4]}****{key[-4:]}"


@pytest.mark.parametrize("reason", [
    f"the key is {KEY}, a doorway ahead",
    f"auth {masked(KEY)} ok; a doorway ahead",
    f"half of it: {KEY[-12:]}; a doorway ahead",
    "Bearer abcdefghijklmnop; a doorway ahead",
    "someone's sk-proj-AbCdEfGhIjKlMnOp; a doorway ahead",
])
def test_a_key_echoed_in_a_good_reply_is_scrubbed(reason):
    import json

    with ChatServer([{"content": json.dumps({"score": 0.5, "reason": reason})}]) as srv:
        r = ask(backend(srv))
    assert r.ok and r.score == pytest.approx(0.5)
    assert "a doorway ahead" in r.reason and "***" in r.reason
    assert KEY not in r.reason and masked(KEY) not in r.reason and KEY[-8:] not in r.reason
    assert "abcdefghijklmnop" not in r.reason and "AbCdEfGhIjKlMnOp" not in r.reason


def test_a_masked_key_in_a_failure_is_scrubbed():
    with ChatServer([{"status": 401, "json": {"error": {"message": f"Incorrect API key provided: {masked(KEY)}"}}}]) as srv:
        r = ask(backend(srv))
    assert r.error == "http_401" and masked(KEY) not in r.reason and "***" in r.reason


def test_params_are_strict_and_bounded():
    from pydantic import ValidationError

    for bad in ({"price_input_per_mtok": float("inf")}, {"max_usd": float("nan")}, {"max_queries": True},
                {"timeout_s": "30"}, {"max_retries": 2.0}, {"price_output_per_mtok": 1e9}):
        with pytest.raises(ValidationError):
            OpenAIBackend.Params(**bad)
    assert OpenAIBackend.Params(timeout_s=5).timeout_s == 5.0  # a float field takes an int


def test_an_env_worker_builds_its_backend_with_its_share(tiny_spec_dict):
    """The trainer's worker factory passes (index, count); the env hands it to the VLM backend."""
    from semx.envpool import default_env

    tiny_spec_dict["vlm"] = {"plugin": "openai", "params": {"base_url": "http://127.0.0.1:9/v1", "api_key_env": None,
                                                             "max_queries": 5, "max_usd": 0.9}}
    env = default_env(tiny_spec_dict, None, 1, 3)
    try:
        env._ensure_vlm()
        backend = getattr(env.vlm, "backend", env.vlm)
        assert isinstance(backend, OpenAIBackend)
        assert (backend._max_queries, backend._max_usd) == (2, pytest.approx(0.3))
    finally:
        env.close()
