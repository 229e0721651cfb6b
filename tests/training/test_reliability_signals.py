"""Signals: Ctrl-C does not wait for a stalled VLM request; a second signal stops at once but
still marks the run interrupted, says what it did, and keeps the VLM counters; SIGINT that
arrives ignored (a background job) stays ignored while SIGTERM still stops the run.

The in-process tests send the signals from inside the run (a callback, a checkpoint write), so
each lands at a known point; the subprocess tests use a real stalled server and real signals.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import torch
import yaml
from typer.testing import CliRunner

from semx.training import checkpoints as ckpt
from semx.cli import app
from semx.training.events import Callback

from tests.helpers.chat_server import ChatServer
from tests.helpers.specs import boxes_scene, tiny_env

torch.set_num_threads(1)

SEMX = [sys.executable, "-m", "semx"]
KEY_ENV = "SEMX_SIGNAL_TEST_KEY"
KEY = "sk-signal-test-0123456789abcdef"


def spec_dict(steps=120, vlm=None, every=50):
    data = {
        "seed": 5,
        "scene": boxes_scene(),
        "env": tiny_env(max_steps=30),
        "reward": {"layers": [{"name": "semantic", "params": {"consecutive_penalty": 0.0}}]},
        # random actions all along: a query about every 4th step
        "agent": {"actor_hidden": [16], "critic_hidden": [16], "batch_size": 8, "learning_starts": 100_000,
                  "buffer_size": 500, "torch_threads": 1},
        "curriculum": [{"name": "semantic", "weights": {"semantic": 1.0}, "steps": steps}],
        "train": {"checkpoint_every": every, "keep_checkpoints": 3, "log_every": 10, "tensorboard": False},
    }
    if vlm is not None:
        data["vlm"] = vlm
    return data


def openai_vlm(url, **params):
    return {"plugin": "openai", "cache": {"mode": "off"},
            "params": {"base_url": url, "api_key_env": KEY_ENV, "max_retries": 0, "timeout_s": 20.0, **params}}


def write(tmp_path, data, name="s.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


class SendSignals(Callback):
    """Sends SIGINT to this process at given steps, and/or at the start of on_train_end."""

    def __init__(self, at_steps=(), at_train_end=False):
        self.at_steps, self.at_train_end = set(at_steps), at_train_end

    def on_step(self, trainer, event):
        if event.global_step in self.at_steps:
            os.kill(os.getpid(), signal.SIGINT)
        return True

    def on_train_end(self, trainer, result):
        if self.at_train_end:
            os.kill(os.getpid(), signal.SIGINT)


def run_in_process(monkeypatch, args, inject=None):
    """``semx train ARGS`` in this process, with ``inject`` as the first callback."""
    import semx.training.run_training  # it calls run_callbacks by its own name

    original = semx.training.run_training.run_callbacks
    if inject is not None:
        semx.training.run_training.run_callbacks = lambda *a, **k: [inject, *original(*a, **k)]
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        result = CliRunner().invoke(app, ["train", *args, "--quiet"])
    finally:
        semx.training.run_training.run_callbacks = original
    assert {s: signal.getsignal(s) for s in before} == before  # handlers put back
    return result


def meta(run):
    return json.loads((run / "metadata.json").read_text())


def one_line(output):
    lines = [line for line in output.splitlines() if line.startswith("stopped at once")]
    assert len(lines) == 1, output
    return lines[0]


def test_a_second_signal_after_the_first_stops_at_once_and_writes_a_quick_checkpoint(tmp_path, monkeypatch):
    # the first SIGINT at step 30 asks for a stop; the second comes before the stop's checkpoint
    # is begun, at a step boundary: the checkpoint is small, so it is still written
    spec = write(tmp_path, spec_dict())
    res = run_in_process(monkeypatch, [str(spec), "--name", "r", "--output-dir", str(tmp_path / "out")],
                         SendSignals(at_steps={30}, at_train_end=True))
    run = tmp_path / "out" / "r"
    assert res.exit_code == 130, res.output
    line = one_line(res.output)
    assert "second Ctrl-C (SIGINT) at step 30: checkpoint step-000000030.pt written" in line
    assert f"semx train --resume {run}" in line
    m = meta(run)
    assert m["status"] == "interrupted" and m["stopped"] == "at once" and m["checkpoint"] == "step-000000030.pt"
    assert "error" not in m
    data = ckpt.load(run / "checkpoints" / "step-000000030.pt")
    assert data["counters"]["global_step"] == 30 and data["buffer"]["size"] == 30


def test_a_second_signal_during_the_checkpoint_write_keeps_the_earlier_ones(tmp_path, monkeypatch):
    import semx.training.checkpoints as checkpoint_module

    spec = write(tmp_path, spec_dict())
    real_save = checkpoint_module.torch.save
    armed = {"on": False}

    class Arm(SendSignals):
        def on_step(self, trainer, event):
            if event.global_step == 70:
                armed["on"] = True
            return super().on_step(trainer, event)

    def save(payload, fh, *a, **k):
        if armed["on"] and "step-000000070" in str(getattr(fh, "name", "")):
            os.kill(os.getpid(), signal.SIGINT)  # the handler runs here, inside the write
        return real_save(payload, fh, *a, **k)

    monkeypatch.setattr(checkpoint_module.torch, "save", save)
    res = run_in_process(monkeypatch, [str(spec), "--name", "w", "--output-dir", str(tmp_path / "out")],
                         Arm(at_steps={70}))
    run = tmp_path / "out" / "w"
    assert res.exit_code == 130, res.output
    line = one_line(res.output)
    assert "at step 70: no checkpoint written (the signal came while a checkpoint was being written)" in line
    assert "continue from step-000000050.pt, 20 steps back" in line
    assert [p.name for p in ckpt.step_checkpoints(run / "checkpoints")] == ["step-000000050.pt"]
    assert not list((run / "checkpoints").glob(".*"))  # no temp file left behind
    m = meta(run)
    assert m["status"] == "interrupted" and m["checkpoint"] is None and m["global_step"] == 70

    monkeypatch.setattr(checkpoint_module.torch, "save", real_save)
    done = run_in_process(monkeypatch, ["--resume", str(run)])
    assert done.exit_code == 0, done.output
    final, _ = ckpt.load_latest(run / "checkpoints")
    assert final["counters"]["global_step"] == 120 and meta(run)["status"] == "completed"


def test_a_second_signal_mid_step_writes_no_checkpoint_and_says_so(tmp_path, monkeypatch):
    # a third-party backend that blocks without looking at the stop request: the first SIGINT
    # cannot end its query, the second stops in the middle of the step
    from semx.vlm.scene_oracle import SceneOracleBackend

    calls = {"n": 0}
    real_query = SceneOracleBackend.query

    def stuck(self, request):
        calls["n"] += 1
        if calls["n"] == 8:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.2)  # the first signal is handled here, and the sleep goes on
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(30)  # never reached to its end: the second signal raises inside it
        return real_query(self, request)

    monkeypatch.setattr(SceneOracleBackend, "query", stuck)
    spec = write(tmp_path, spec_dict())
    t0 = time.monotonic()
    res = run_in_process(monkeypatch, [str(spec), "--name", "m", "--output-dir", str(tmp_path / "out")])
    assert time.monotonic() - t0 < 25
    run = tmp_path / "out" / "m"
    assert res.exit_code == 130, res.output
    line = one_line(res.output)
    assert "no checkpoint written (the signal came in the middle of a step)" in line
    m = meta(run)
    assert m["status"] == "interrupted" and m["stopped"] == "at once" and m["checkpoint"] is None


def test_vlm_requests_after_the_last_checkpoint_are_kept_across_a_stop_at_once(tmp_path, monkeypatch):
    """Requests sent after the last checkpoint were paid for: a stop that writes no checkpoint
    keeps them in vlm_state.json, and the resumed run counts them in its budget and cost."""
    import semx.training.checkpoints as checkpoint_module

    monkeypatch.setenv(KEY_ENV, KEY)
    with ChatServer([{"content": '{"score": 0.5, "reason": "ok"}'}]) as srv:
        spec = write(tmp_path, spec_dict(vlm=openai_vlm(srv.base_url)))
        real_save = checkpoint_module.torch.save
        seen = {}

        class AtStep(SendSignals):
            def on_step(self, trainer, event):
                if event.global_step == 50:
                    seen["at_50"] = srv.count
                if event.global_step == 90:
                    seen["at_90"] = srv.count
                return super().on_step(trainer, event)

        def save(payload, fh, *a, **k):
            if "step-000000090" in str(getattr(fh, "name", "")):
                os.kill(os.getpid(), signal.SIGINT)
            return real_save(payload, fh, *a, **k)

        monkeypatch.setattr(checkpoint_module.torch, "save", save)
        res = run_in_process(monkeypatch, [str(spec), "--name", "v", "--output-dir", str(tmp_path / "out")],
                             AtStep(at_steps={90}))
        run = tmp_path / "out" / "v"
        assert res.exit_code == 130, res.output
        assert seen["at_90"] > seen["at_50"]  # requests were made after the step-50 checkpoint
        state = json.loads((run / "vlm_state.json").read_text())
        assert state["global_step"] == 90 and state["state"]["counters"]["live_queries"] == srv.count
        monkeypatch.setattr(checkpoint_module.torch, "save", real_save)

        done = run_in_process(monkeypatch, ["--resume", str(run)])
        assert done.exit_code == 0, done.output
        stats = meta(run)["vlm_stats"]
        # every request the server saw is counted, those of the steps done twice included
        assert stats["live_queries"] == srv.count and stats["requests"] == srv.count
        assert KEY not in (run / "vlm_state.json").read_text()


@pytest.mark.parametrize("stall_s", [30.0])
def test_ctrl_c_does_not_wait_for_a_stalled_vlm_request(tmp_path, stall_s):
    env = {**os.environ, KEY_ENV: KEY}
    script = [{"content": '{"score": 0.5, "reason": "ok"}'}] * 3 + [{"delay": stall_s, "content": "{}"}]
    with ChatServer(script) as srv:
        spec = write(tmp_path, spec_dict(steps=400, vlm=openai_vlm(srv.base_url, max_retries=3, timeout_s=20.0),
                                         every=1000))
        proc = subprocess.Popen([*SEMX, "train", str(spec), "--name", "stall", "--output-dir", "out", "--quiet"],
                                cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        deadline = time.monotonic() + 180
        while srv.count < 4:  # the fourth request stalls for 30 s
            assert time.monotonic() < deadline and proc.poll() is None, proc.communicate()
            time.sleep(0.02)
        time.sleep(0.3)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        stopped_in = time.monotonic() - t0
    print(f"stopped {stopped_in:.2f} s after SIGINT, with a request stalled for {stall_s:g} s")
    assert proc.returncode == 130, err
    assert stopped_in < 5.0, stopped_in  # 22 s with a 20 s timeout before; about 0.1-0.5 s here
    run = tmp_path / "out" / "stall"
    data, _ = ckpt.load_latest(run / "checkpoints")
    vlm = data["vlm"]["counters"]
    assert vlm["live_queries"] == 4 and vlm["requests"] == 4 and vlm["retries"] == 0
    assert data["vlm"]["failure_kinds"] == {"interrupted": 1}
    m = meta(run)
    assert m["status"] == "interrupted" and m["global_step"] == data["counters"]["global_step"]
    assert m["vlm_failures"]["by_error"] == {"interrupted": 1}
    assert "continue with: semx train --resume" in out


def test_sigint_ignored_at_start_stays_ignored_and_sigterm_stops(tmp_path):
    """A background job of a non-interactive shell starts with SIGINT ignored: semx leaves it so
    (the shell meant it); SIGTERM stops the run, a second SIGTERM at once."""
    spec = write(tmp_path, spec_dict(steps=100_000, every=100))
    proc = subprocess.Popen([*SEMX, "train", str(spec), "--name", "bg", "--output-dir", "out", "--quiet"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    run = tmp_path / "out" / "bg"
    deadline = time.monotonic() + 180
    while not ckpt.step_checkpoints(run / "checkpoints"):
        assert time.monotonic() < deadline and proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    time.sleep(1.0)
    assert proc.poll() is None  # ignored, as the shell asked
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    m = meta(run)
    assert m["status"] == "interrupted" and "error" not in m
    data, _ = ckpt.load_latest(run / "checkpoints")
    assert data["counters"]["global_step"] == m["global_step"]
