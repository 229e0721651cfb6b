"""Baselines as plugins: the spec's eval.baselines and --policy name them, their params are
checked before anything runs, and a bad one is one line naming the field, with exit 2."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from semx.baselines import check_baselines, choose_baselines, parse_policy, split_policies
from semx.cli import app
from semx.errors import SemxError, SpecError
from semx.registry import Registry
from semx.spec import BaselineSpec, spec_from_mapping


def test_policy_items_split_outside_parentheses_and_options_read_as_yaml():
    assert split_policies("agent, frontier(a=1,b=x), nbv") == ["agent", "frontier(a=1,b=x)", "nbv"]
    assert parse_policy("frontier(turn_cost=0.5,legacy=true,name=abc)") == (
        "frontier", {"turn_cost": 0.5, "legacy": True, "name": "abc"})
    assert parse_policy("random") == ("random", {})
    for bad in ("frontier(a=1", "frontier)a(", "frontier(a)", "(a=1)"):
        with pytest.raises(SemxError, match="--policy"):
            [parse_policy(item) for item in split_policies(bad)]


def test_choose_rows_by_label_or_plugin_name():
    spec = spec_from_mapping({"eval": {"baselines": [
        {"name": "random"}, {"name": "frontier", "label": "frontier-slow", "params": {"give_up_steps": 80}}]}})
    agent, rows = choose_baselines(spec, None, default_agent=False)
    assert not agent and [r.row for r in rows] == ["random", "frontier-slow"]
    assert choose_baselines(spec, None, default_agent=True) == (True, [])
    agent, rows = choose_baselines(spec, "agent,frontier-slow,frontier(give_up_steps=10)", default_agent=True)
    assert agent
    assert [(r.row, r.name, r.params) for r in rows] == [
        ("frontier-slow", "frontier", {"give_up_steps": 80}),
        ("frontier(give_up_steps=10)", "frontier", {"give_up_steps": 10})]


def test_bad_params_and_unknown_names_fail_before_anything_runs():
    with pytest.raises(SpecError) as info:
        check_baselines([BaselineSpec(name="frontier", params={"give_up": 3}), BaselineSpec(name="fronteir")])
    lines = [str(p) for p in info.value.problems]
    assert lines[0] == "--policy: frontier.give_up: unknown field (plugin baseline 'frontier')"
    assert lines[1].startswith("--policy: fronteir: no baseline plugin named 'fronteir' (did you mean 'frontier'?)")
    with pytest.raises(SpecError, match="named twice"):
        check_baselines([BaselineSpec(name="random"), BaselineSpec(name="random")])


def test_spec_rows_need_distinct_labels():
    with pytest.raises(SpecError, match="row label 'frontier' appears twice"):
        spec_from_mapping({"eval": {"baselines": [{"name": "frontier"}, {"name": "frontier"}]}})


def test_validate_checks_baseline_params(tmp_path):
    path = tmp_path / "spec.yaml"
    path.write_text("eval:\n  baselines:\n    - {name: frontier, params: {cell_m: -1}}\n", encoding="utf-8")
    result = CliRunner().invoke(app, ["validate", str(path)])
    assert result.exit_code == 2
    assert f"{path}: eval.baselines[0].params.cell_m:" in result.output
    assert "Traceback" not in result.output


def test_every_builtin_baseline_is_a_registered_plugin_with_strict_params():
    reg = Registry()
    names = reg.names("baseline")
    assert {"random", "frontier"} <= set(names)
    for name in names:
        factory = reg.load("baseline", name)
        assert factory.Params.model_config.get("extra") == "forbid", name
        assert isinstance(factory.privileged, bool), name


def test_builtin_baselines_pass_the_plugin_authors_contract_check():
    from semx.baselines import baseline_context, make_baseline
    from semx.protocols import CameraIntrinsics, PluginContext
    from semx.scenes.testboxes import TestBoxesScene
    from semx.testing import check_baseline

    camera = CameraIntrinsics(64, 48, 90.0)
    scene = TestBoxesScene(TestBoxesScene.Params(renderer="tiny"), PluginContext(camera=camera))
    try:
        for name in Registry().names("baseline"):
            if Registry().load("baseline", name).privileged:
                continue  # reads the scene's ground truth through a full env
            actions = check_baseline(make_baseline(name, ctx=baseline_context(camera)), scene, "boxes-01", steps=15)
            assert len(actions) == 15
    finally:
        scene.close()


def test_the_contract_check_catches_a_nondeterministic_baseline():
    import itertools

    from semx.baselines.random import RandomPolicy
    from semx.testing import check_baseline

    class Drifting(RandomPolicy):
        counter = itertools.count()

        def reset(self, seed: int) -> None:
            super().reset(seed + next(self.counter))  # ignores the seed it is given

    with pytest.raises(AssertionError, match="same seed gave different actions"):
        check_baseline(Drifting())
