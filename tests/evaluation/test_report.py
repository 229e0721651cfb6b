"""``semx report``: a tiny trained and evaluated run becomes one Markdown or HTML page."""

from __future__ import annotations

import base64
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner


from semx.cli import app

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()


@pytest.fixture(scope="module")
def run(tmp_path_factory, tiny_quickstart) -> Path:
    tmp = tmp_path_factory.mktemp("report")
    spec = tiny_quickstart(tmp, steps=30, max_steps=15, buffer_size=300)
    res = runner.invoke(app, ["train", str(spec), "--name", "r", "--output-dir", str(tmp / "runs"), "-q"])
    assert res.exit_code == 0, res.output
    run = tmp / "runs" / "r"
    res = runner.invoke(app, ["eval", str(run), "--scenes", "boxes-04", "--episodes", "1", "--steps", "10",
                              "--policy", "agent,frontier", "--quiet"])
    assert res.exit_code == 0, res.output
    return run


def test_markdown_report_has_every_part(run: Path):
    res = runner.invoke(app, ["report", str(run)])
    assert res.exit_code == 0, res.output
    text = (run / "report.md").read_text()
    for heading in ("## At a glance", "## Spec", "## Run metadata", "## Training curves", "## Evaluation"):
        assert heading in text
    assert "| Policy | Max PL (m) | TDO | TCS |" in text
    assert "Phase 3 (semantic)" in text and "frontier" in text
    assert "w geometric" in text  # the curriculum's weights
    for img in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text):
        assert (run / img).is_file() and (run / img).read_bytes()[:4] == b"\x89PNG"
    assert (run / "report_files" / "training_curves.png").is_file()


def test_html_report_is_one_file_with_embedded_images(run: Path, tmp_path: Path):
    out = tmp_path / "r.html"
    res = runner.invoke(app, ["report", str(run), "--format", "html", "--out", str(out)])
    assert res.exit_code == 0, res.output
    page = out.read_text()
    images = re.findall(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'", page)
    assert len(images) == 3  # training curves, trajectories and coverage against steps
    assert all(base64.b64decode(i)[:4] == b"\x89PNG" for i in images)
    assert "<table>" in page and "src='http" not in page and not (tmp_path / "report_files").exists()


def test_report_errors(tmp_path: Path):
    res = runner.invoke(app, ["report", str(tmp_path / "nope")])
    assert res.exit_code == 2 and "no such run folder" in res.output
    res = runner.invoke(app, ["report", str(tmp_path), "--format", "pdf"])
    assert res.exit_code == 2 and "--format" in res.output


def test_an_html_report_leaves_the_markdown_report_whole(run: Path):
    assert runner.invoke(app, ["report", str(run)]).exit_code == 0
    assert runner.invoke(app, ["report", str(run), "--format", "html"]).exit_code == 0
    text = (run / "report.md").read_text()
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert images and all((run / img).is_file() for img in images)


def test_the_report_names_each_learner_with_its_own_settings():
    from semx.evaluation.report import _agent_line
    from semx.spec import AgentSpec

    assert _agent_line(AgentSpec()).startswith("DDPG, actor [256, 256]")
    assert _agent_line(AgentSpec(algo="dqn", n_step=3)).startswith("double DQN") and "3-step targets" in _agent_line(
        AgentSpec(algo="dqn", n_step=3))
    assert _agent_line(AgentSpec(algo="qrdqn", quantiles=8)).startswith("QR-DQN (sb3-contrib), 8 quantiles")
    ppo = _agent_line(AgentSpec(algo="ppo", ppo={"n_steps": 512}))
    assert ppo.startswith("stable-baselines3 PPO") and "rollout 512" in ppo and "buffer" not in ppo
    assert _agent_line(AgentSpec(algo="maskable-ppo")).startswith("sb3-contrib MaskablePPO")
