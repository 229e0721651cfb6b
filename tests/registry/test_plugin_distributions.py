"""Third-party distributions, really installed: the example plugin and a deliberately broken one.

They are pip-installed into a private folder (never into the running environment), which is
then put on sys.path / PYTHONPATH, exactly as an installed distribution is found.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from semx.errors import PluginError
from semx.registry import Registry

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "plugins" / "semx-example"
BROKEN = ROOT / "tests" / "plugins" / "semx-broken"


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    target = tmp_path_factory.mktemp("site")
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
         "--target", str(target), str(EXAMPLE), str(BROKEN)],
        check=True, capture_output=True, text=True,
    )
    return target


@pytest.fixture
def registry(site, monkeypatch):
    monkeypatch.syspath_prepend(str(site))
    return Registry()


def semx_cli(site, *args):
    env = dict(os.environ, PYTHONPATH=str(site), COLUMNS="200")
    return subprocess.run([sys.executable, "-m", "semx", *args], capture_output=True, text=True, env=env)


def test_example_plugin_is_found_with_its_distribution(registry):
    infos = {(i.kind, i.name): i for i in registry.available()}
    layer = infos[("reward_layer", "visited-cells")]
    assert (layer.dist, layer.version) == ("semx-example", "0.1.0")
    assert infos[("vlm_backend", "constant")].dist == "semx-example"


def test_example_plugin_is_used_in_a_reward_stack(registry):
    from semx.protocols import Action, Pose
    from semx.rewards.stack import RewardStack
    from semx.testing import make_frame, make_step

    layer = registry.create("reward_layer", "visited-cells", {"cell_m": 1.0})
    stack = RewardStack({"cells": layer}, {"cells": 0.5}, collision_penalty=-2.0)
    r1, terms, metrics = stack.score(make_step(0, Action.MOVE_FORWARD, frame=make_frame(pose=Pose(0.2, 0.2, 0))))
    r2, _, _ = stack.score(make_step(1, Action.MOVE_FORWARD, frame=make_frame(pose=Pose(0.4, 0.2, 0))))
    assert (r1, r2, terms, metrics["cells/cells"]) == (0.5, 0.0, {"cells": 1.0}, 1.0)


def test_a_plugin_whose_import_raises_is_named_and_others_keep_working(registry):
    with pytest.raises(PluginError) as info:
        registry.load("reward_layer", "explodes")
    msg = str(info.value)
    assert "semx-broken 0.0.1" in msg and "explodes = semx_broken.explodes:Layer" in msg
    assert "broken on purpose" in msg
    # the rest of the group still loads
    assert registry.load("reward_layer", "visited-cells").__name__ == "VisitedCellsLayer"
    statuses = {s.info.name: s for s in registry.check("reward_layer")}
    assert not statuses["explodes"].ok and statuses["visited-cells"].ok


def test_a_plugin_that_breaks_its_protocol_is_named(registry):
    with pytest.raises(PluginError) as info:
        registry.load("detector", "not-a-detector")
    assert "semx-broken" in str(info.value)
    assert "lacks method `set_vocabulary`" in str(info.value)


def test_cli_lists_and_checks_third_party_plugins(site):
    listed = semx_cli(site, "plugins", "list")
    assert listed.returncode == 0, listed.stderr
    assert "visited-cells" in listed.stdout and "semx-example" in listed.stdout
    assert "explodes" in listed.stdout  # listing imports nothing, so a broken plugin is listed
    checked = semx_cli(site, "plugins", "check", "--kind", "reward_layer")
    assert checked.returncode == 1
    assert "broken on purpose" in checked.stdout
    assert "Traceback" not in checked.stdout + checked.stderr


def test_a_third_party_baseline_is_listed_and_evaluated(site, tmp_path):
    listed = semx_cli(site, "plugins", "list", "--kind", "baseline")
    assert listed.returncode == 0, listed.stderr
    assert "wall-follower" in listed.stdout and "semx-example" in listed.stdout
    spec = tmp_path / "boxes.yaml"
    spec.write_text("scene: {plugin: test-boxes, scenes: all, params: {renderer: tiny}}\n"
                    "env: {width: 64, height: 48, state_size: 16, max_steps: 30}\n"
                    "eval: {baselines: [{name: wall-follower, params: {clear_m: 0.5}}, {name: random}]}\n",
                    encoding="utf-8")
    out = tmp_path / "eval"
    done = semx_cli(site, "eval", "--spec", str(spec), "--scenes", "boxes-01", "--episodes", "1", "--workers", "0",
                    "--out", str(out), "-q")
    assert done.returncode == 0, done.stdout + done.stderr
    import json

    labels = [json.loads(line)["label"] for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert labels == ["wall-follower", "random"]
    bad = semx_cli(site, "eval", "--spec", str(spec), "--policy", "wall-follower(clear=1)", "--out", str(out), "-q")
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines()[-1] == (
        "--policy: wall-follower(clear=1).clear: unknown field (plugin baseline 'wall-follower')")
