"""What a run does when its VLM misbehaves: a VLM that always fails or raises, and a healthy one."""

from __future__ import annotations


import pytest
import torch


from tests.helpers.chat_server import ChatServer
from tests.helpers.runs import cli_train, meta, records, spec_dict

torch.set_num_threads(1)

KEY_ENV = "SEMX_RELIABILITY_KEY"


# -- 2. a VLM whose every query fails ---------------------------------------------------------


@pytest.mark.parametrize("failure", ["http_401", "connection"])
def test_a_run_whose_every_vlm_query_fails_warns_and_records_it(tmp_path, monkeypatch, failure):
    monkeypatch.setenv(KEY_ENV, "sk-reliability-0123456789")
    with ChatServer([{"status": 401, "json": {"error": {"message": "bad key"}}}]) as srv:
        url = srv.base_url
        if failure == "http_401":
            vlm = {"plugin": "openai", "params": {"base_url": url, "api_key_env": KEY_ENV, "max_retries": 0}}
            result, run = cli_train(tmp_path, spec_dict(vlm=vlm))
    if failure == "connection":  # the port is closed now
        vlm = {"plugin": "openai", "params": {"base_url": url, "api_key_env": KEY_ENV, "max_retries": 0,
                                              "timeout_s": 2.0}}
        result, run = cli_train(tmp_path, spec_dict(vlm=vlm))
    assert result.exit_code == 3, result.output  # degraded: above vlm.max_failure_share (tests/training/test_run_status.py)
    warnings = [line for line in result.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 2, result.stderr  # once when the rate is high, once at the end
    assert f"10 of the first 10 VLM queries failed ({failure} 10)" in warnings[0]
    m = meta(run)
    n = m["vlm_failures"]["queries"]
    print(f"{failure}: {n} of {n} queries failed, warned at 10 and at the end")
    assert n >= 10 and m["vlm_failures"]["failed"] == n and m["vlm_failures"]["by_error"] == {failure: n}
    assert f"{n} of {n} VLM queries of this run failed ({failure} {n})" in warnings[1]
    assert m["status"] == "degraded" and m["vlm_stats"]["failures"] == n
    scalars = [r for r in records(run) if r["type"] == "scalars"]
    assert scalars[-1]["vlm/results_failed"] == n and scalars[-1][f"vlm/results_failed_{failure}"] == n
    episodes = [r for r in records(run) if r["type"] == "episode"]
    assert sum(e["vlm_failures"] for e in episodes) == sum(e["vlm_queries"] for e in episodes) > 0


def test_a_vlm_backend_that_always_raises_is_recorded_and_warned(tmp_path, monkeypatch):
    from semx.vlm.scene_oracle import SceneOracleBackend

    def broken(self, request):
        raise RuntimeError("backend bug")

    monkeypatch.setattr(SceneOracleBackend, "query", broken)
    result, run = cli_train(tmp_path, spec_dict())
    assert result.exit_code == 3, result.output  # degraded: every query failed
    m = meta(run)
    n = m["vlm_failures"]["queries"]
    assert n > 0 and m["vlm_internal_errors"] == n and m["vlm_failures"]["by_error"] == {"internal": n}
    assert f"{n} of them raised inside the backend (vlm_internal_errors)" in result.stderr
    scalars = [r for r in records(run) if r["type"] == "scalars"]
    assert scalars[-1]["vlm/internal_errors"] == n


def test_a_healthy_vlm_gives_no_warning(tmp_path):
    result, run = cli_train(tmp_path, spec_dict())
    assert result.exit_code == 0 and "warning" not in result.stderr, result.stderr
    m = meta(run)
    assert m["vlm_failures"]["queries"] > 0 and m["vlm_failures"]["failed"] == 0 and m["vlm_internal_errors"] == 0
