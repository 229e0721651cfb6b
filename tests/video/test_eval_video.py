"""``semx eval --video N``: the first N episodes of each policy are filmed, and nothing else changes."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from semx.cli import app
from semx.evaluation.evaluator import evaluate
from semx.evaluation.videos import VideoRequest, read_index, slug

TIMING = {"wall_s", "steps_per_s"}
runner = CliRunner()


def _plain(records):
    return [{k: v for k, v in r.to_json().items() if k not in TIMING} for r in records]


@pytest.mark.parametrize("workers", [0, 2])
def test_filming_changes_no_record_and_films_the_first_episodes_of_each_policy(tiny_spec, tmp_path, workers):
    kw = dict(baselines=["random", "frontier"], scenes="boxes-01,boxes-02", episodes=2, steps=8, workers=workers)
    bare = evaluate(tiny_spec, **kw)
    filmed = evaluate(tiny_spec, video=VideoRequest(str(tmp_path / "videos"), 3), **kw)
    assert _plain(filmed.records) == _plain(bare.records)
    names = sorted(p.name for p in (tmp_path / "videos").iterdir())
    # the first 3 of 4 episodes of each policy, in the protocol's order: boxes-01 ep 1-2, boxes-02 ep 1
    want = sorted(f"{policy}-{scene}-ep{ep}.webm" for policy in ("random", "frontier")
                  for scene, ep in (("boxes-01", 1), ("boxes-01", 2), ("boxes-02", 1)))
    assert names == want


def test_the_cli_writes_the_videos_and_their_index(tiny_spec_dict, tmp_path):
    import yaml

    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(tiny_spec_dict))
    out = tmp_path / "eval"
    res = runner.invoke(app, ["eval", "--spec", str(spec), "--policy", "random", "--scenes", "boxes-01",
                              "--episodes", "2", "--steps", "6", "--video", "1", "--out", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    index = read_index(out)
    assert [(v["policy"], v["scene_id"], v["episode"], v["mime"]) for v in index] == [
        ("random", "boxes-01", 0, "video/webm")]
    assert (out / index[0]["file"]).is_file() and index[0]["file"] == f"videos/{slug('random')}-boxes-01-ep1.webm"
    assert json.loads((out / "videos" / "videos.json").read_text()) == index


def test_bad_video_requests_are_one_line_before_any_episode(tiny_spec_dict, tmp_path):
    import yaml

    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(tiny_spec_dict))
    base = ["eval", "--spec", str(spec), "--policy", "random", "--scenes", "boxes-01", "--episodes", "1",
            "--steps", "4", "--quiet"]
    res = runner.invoke(app, [*base, "--video", "-1", "--out", str(tmp_path / "a")])
    assert res.exit_code == 2
    assert res.output.strip().splitlines() == ["--video: expected a number of episodes per policy, 0 or more, not -1"]
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    res = runner.invoke(app, [*base, "--video", "1", "--out", str(blocker / "eval")])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"--out: cannot write to {blocker / 'eval'}")
    assert not (tmp_path / "a").exists() or not any((tmp_path / "a").iterdir())


def test_play_films_the_episode_eval_runs_from_that_pose(tiny_spec_dict, tiny_spec, tmp_path):
    import yaml

    from semx.evaluation.play import play

    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(tiny_spec_dict))
    evaluated = evaluate(tiny_spec, baselines=["frontier"], scenes="boxes-02", episodes=3, steps=10, workers=0)
    played = play(policy="frontier", scene="boxes-02", pose=2, steps=10, spec_path=spec, out=tmp_path / "f.webm")
    assert _plain([played.record]) == _plain([evaluated.records[2]])
    assert played.video.path == tmp_path / "f.webm" and played.video.path.is_file()
    res = runner.invoke(app, ["play", "--spec", str(spec), "--policy", "frontier", "--scene", "boxes-02",
                              "--phase", "1"])
    assert res.exit_code == 2 and res.output.strip() == "--phase: only the agent has phases; a baseline has none"
    res = runner.invoke(app, ["play", "--spec", str(spec), "--policy", "random,frontier", "--scene", "boxes-02"])
    assert res.exit_code == 2 and res.output.strip() == "--policy: film one policy at a time, not 2"


def test_play_films_a_runs_agent_at_its_last_phase(tmp_path):
    from tests.helpers.runs import cli_train, spec_dict

    data = spec_dict(steps=40, layers=[{"name": "geometric"}], weights={"geometric": 1.0})
    res, run = cli_train(tmp_path, data)
    assert res.exit_code == 0, res.output
    out = runner.invoke(app, ["play", str(run), "--scene", "boxes-01", "--steps", "6", "--quiet"])
    assert out.exit_code == 0, out.output
    assert "Phase 1 (p) on boxes-01, start pose 0: 6 steps" in out.output
    assert (run / "play" / "phase-1-p-boxes-01-pose0.webm").is_file()
    out = runner.invoke(app, ["play", str(run), "--scene", "boxes-01", "--phase", "4", "--quiet"])
    assert out.exit_code == 2 and "--phase:" in out.output and "not 4" in out.output


def test_the_reports_link_the_videos_and_show_room_types(tiny_spec_dict, tmp_path):
    import yaml

    tiny_spec_dict["output_dir"] = str(tmp_path / "runs")
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(tiny_spec_dict))
    res = runner.invoke(app, ["eval", "--spec", str(spec), "--policy", "random", "--scenes", "boxes-01",
                              "--episodes", "2", "--steps", "5", "--video", "1", "--quiet"])
    assert res.exit_code == 0, res.output
    run = tmp_path / "runs" / "baselines"
    other = tmp_path / "elsewhere" / "r.html"
    for fmt, out in (("md", None), ("html", None), ("html", other)):
        args = ["report", str(run), "--format", fmt] + (["--out", str(out)] if out else [])
        assert runner.invoke(app, args).exit_code == 0
    md = (run / "report.md").read_text()
    assert "### Per room type" in md and "| boxes |" in md
    assert "- [random](eval/videos/random-boxes-01-ep1.webm)" in md
    page = (run / "report.html").read_text()
    assert "<source src='eval/videos/random-boxes-01-ep1.webm' type='video/webm'>" in page
    # a report written elsewhere links the same file from where it is
    assert "<source src='../runs/baselines/eval/videos/random-boxes-01-ep1.webm'" in other.read_text()
