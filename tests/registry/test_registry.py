"""The registry against semx's own installed distribution: found, missing, wrong protocol."""

from typing import ClassVar

import pytest
from pydantic import BaseModel

from semx.errors import PluginError, PluginNotFoundError, SpecError
from semx.protocols import LayerOutput
from semx.registry import KINDS, Registry, protocol_problems
from tests.helpers.specs import boxes_scene


def test_builtins_are_discovered_from_semx_own_entry_points():
    reg = Registry()
    origins = {(i.kind, i.name): i for i in reg.available()}
    for key in [("scene", "rooms"), ("scene", "test-boxes"), ("reward_layer", "geometric"),
                ("reward_layer", "objects"), ("reward_layer", "semantic"), ("reward_layer", "accuracy"),
                ("detector", "oracle-seg"), ("vlm_backend", "openai"), ("vlm_backend", "scene-oracle")]:
        assert key in origins, key
        assert origins[key].dist == "semx"
        assert origins[key].version


def test_unknown_name_gets_a_hint_and_the_installed_list():
    reg = Registry()
    with pytest.raises(PluginNotFoundError) as info:
        reg.load("reward_layer", "geometrc")
    msg = str(info.value)
    assert "did you mean 'geometric'" in msg
    assert "installed:" in msg and "objects" in msg


def test_unknown_kind():
    with pytest.raises(PluginError, match="unknown plugin kind"):
        Registry().names("scenes")


class _GoodParams(BaseModel):
    model_config = {"extra": "forbid"}
    gain: float = 1.0


class _GoodLayer:
    Params = _GoodParams
    requires: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, params, ctx):
        self.gain = params.gain

    def reset(self):
        pass

    def score(self, step):
        return LayerOutput(self.gain)


class _NoScore:
    Params = _GoodParams

    def __init__(self, params, ctx):
        pass

    def reset(self):
        pass


def test_in_process_registration_validates_params_and_builds():
    reg = Registry()
    reg.register("reward_layer", "good", _GoodLayer)
    layer = reg.create("reward_layer", "good", {"gain": 2.5})
    assert layer.gain == 2.5
    with pytest.raises(SpecError) as info:
        reg.create("reward_layer", "good", {"gain": "x", "extra": 1}, path="reward.layers[0].params")
    lines = info.value.lines()
    assert any("reward.layers[0].params.gain" in l and "'good'" in l for l in lines)
    assert any("reward.layers[0].params.extra: unknown field" in l for l in lines)


def test_wrong_protocol_is_refused_with_what_is_missing():
    reg = Registry()
    reg.register("reward_layer", "half", _NoScore)
    with pytest.raises(PluginError, match="lacks method `score`"):
        reg.load("reward_layer", "half")
    assert "has no `Params` pydantic model" in protocol_problems("detector", object())


def test_a_builtin_name_cannot_be_shadowed_in_process():
    with pytest.raises(PluginError, match="already provided"):
        Registry().register("scene", "rooms", _GoodLayer)


def test_kinds_match_the_entry_point_groups():
    assert KINDS == ("scene", "reward_layer", "detector", "vlm_backend", "baseline")


@pytest.mark.parametrize("kind, name, folder", [
    ("scene", "ai2thor", "semx-ai2thor"), ("detector", "yolo-world", "semx-yoloworld"),
    ("reward_layer", "visited-cells", "semx-example"), ("vlm_backend", "constant", "semx-example"),
])
def test_a_missing_plugin_that_ships_in_the_repo_gets_the_install_hint(kind, name, folder):
    from pathlib import Path

    reg = Registry(entry_points=[])  # nothing installed
    with pytest.raises(PluginNotFoundError) as info:
        reg.load(kind, name)
    msg = str(info.value)
    assert f"pip install ./plugins/{folder}" in msg and "\n" not in msg
    pyproject = Path(__file__).resolve().parents[2] / "plugins" / folder / "pyproject.toml"
    assert f"\n{name} = " in pyproject.read_text()  # the hint names the distribution that provides it


def test_no_install_hint_for_a_plugin_that_does_not_ship_here():
    with pytest.raises(PluginNotFoundError) as info:
        Registry(entry_points=[]).load("detector", "grounding-dino")
    assert "pip install" not in str(info.value)


# --------------------------------------------------------------------------------------------
# Built instances are checked too (issue 13)
# --------------------------------------------------------------------------------------------


class _ScoreIsNotAMethod(_GoodLayer):
    def __init__(self, params, ctx):
        self.score = 3


class _RequiresAString(_GoodLayer):
    def __init__(self, params, ctx):
        self.requires = "vlm"


class _RaisesOnBuild(_GoodLayer):
    def __init__(self, params, ctx):
        raise ZeroDivisionError("bug in the plugin")


class _NeedsAKey(_GoodLayer):
    def __init__(self, params, ctx):
        from semx.errors import PluginError

        raise PluginError("set MY_KEY")


class _RequiredParams(BaseModel):
    path: str


class _NeedsParams(_GoodLayer):
    Params = _RequiredParams


def _registry(**plugins):
    reg = Registry(entry_points=[])
    for name, factory in plugins.items():
        reg.register("reward_layer", name.replace("_", "-"), factory)
    return reg


def test_check_builds_each_plugin_and_checks_the_instance():
    reg = _registry(good=_GoodLayer, not_a_method=_ScoreIsNotAMethod, string_requires=_RequiresAString,
                    raises=_RaisesOnBuild, needs_key=_NeedsAKey, needs_params=_NeedsParams)
    status = {s.info.name: s for s in reg.check()}
    assert status["good"].ok and not status["good"].note
    assert not status["not-a-method"].ok and "`score` is not callable" in status["not-a-method"].error
    assert not status["string-requires"].ok and "`requires` is str, not a set of strings" in status["string-requires"].error
    assert not status["raises"].ok and "failed to start with its default params: ZeroDivisionError" in status["raises"].error
    assert status["needs-key"].ok and status["needs-key"].note == "not built here: set MY_KEY"
    assert status["needs-params"].ok and "params.path" in status["needs-params"].note
    assert all(s.ok for s in reg.check(build=False))  # the classes alone honour the protocol


def test_instance_attribute_values_are_checked():
    layer = _GoodLayer(_GoodParams(), None)
    assert protocol_problems("reward_layer", layer) == []
    layer.requires = frozenset({"vlm", "gps"})
    assert protocol_problems("reward_layer", layer) == [
        "`requires` names gps; a layer may require only detections, vlm"]
    backend = type("B", (), {"Params": _GoodParams, "backend_name": 1, "model": "m", "reset": lambda s, seed: None,
                             "query": lambda s, r: None, "stats": lambda s: {}})()
    assert protocol_problems("vlm_backend", backend) == ["`backend_name` is int, not a string"]


def test_create_refuses_an_instance_that_breaks_its_protocol():
    reg = _registry(not_a_method=_ScoreIsNotAMethod)
    reg.load("reward_layer", "not-a-method")  # the class passes
    with pytest.raises(PluginError, match="built an object that does not honour .*`score` is not callable"):
        reg.create("reward_layer", "not-a-method", {})


def _spec(**parts):
    from semx.spec import spec_from_mapping

    return spec_from_mapping({"scene": boxes_scene(scenes=None),
                              "env": {"width": 64, "height": 48, "state_size": 16}, **parts})


def test_spec_plugin_problems_resolves_every_scene_selector():
    from semx.registry import spec_plugin_problems

    spec = _spec(scene={"plugin": "test-boxes", "scenes": "bxes-*"},
                 curriculum=[{"name": "a", "steps": 5, "weights": {"geometric": 1.0}, "scenes": "train"},
                             {"name": "b", "steps": 5, "weights": {"geometric": 1.0}, "scenes": ["nope"]}],
                 eval={"scenes": "test"})
    problems = spec_plugin_problems(spec, Registry(), source="s.yaml")
    assert [(p.source, p.path) for p in problems] == [("s.yaml", "scene.scenes"), ("s.yaml", "curriculum[1].scenes")]
    assert "matches no scene" in problems[0].message and "unknown scene 'nope'" in problems[1].message


def test_selectors_of_many_specs_build_the_scene_once(monkeypatch):
    from semx.registry import spec_plugin_problems

    reg = Registry()
    built = []
    real_create = reg.create
    monkeypatch.setattr(reg, "create", lambda kind, *a, **k: built.append(kind) or real_create(kind, *a, **k))
    for seed in range(5):
        assert spec_plugin_problems(_spec(seed=seed), reg) == []
    assert built == ["scene"]


def test_validate_build_names_the_field_of_a_failing_instance(monkeypatch):
    from semx.registry import spec_plugin_problems

    reg = Registry()
    reg.register("reward_layer", "raises", _RaisesOnBuild)
    spec = _spec(reward={"layers": [{"name": "geometric"}, {"name": "r", "plugin": "raises"}]},
                 curriculum=[{"name": "a", "steps": 5, "weights": {"geometric": 1.0}}])
    assert spec_plugin_problems(spec, reg, source="s.yaml") == []  # params and class are fine
    (problem,) = spec_plugin_problems(spec, reg, source="s.yaml", build=True)
    assert (problem.source, problem.path) == ("s.yaml", "reward.layers[1].plugin")
    assert "failed to start: ZeroDivisionError: bug in the plugin" in problem.message


def test_validate_build_needs_the_vlm_key_only_where_train_would(monkeypatch):
    from semx.registry import spec_plugin_problems

    monkeypatch.delenv("NO_SUCH_KEY_VAR", raising=False)
    semantic = [{"name": "s", "steps": 5, "weights": {"semantic": 1.0}}]
    vlm = {"plugin": "openai", "params": {"api_key_env": "NO_SUCH_KEY_VAR"}}
    (problem,) = spec_plugin_problems(_spec(vlm=vlm, curriculum=semantic), Registry(), source="s.yaml", build=True)
    assert problem.path == "vlm.plugin" and "'NO_SUCH_KEY_VAR' is not set" in problem.message
    replay = dict(vlm, cache={"mode": "replay", "path": "/nonexistent/cache.sqlite"})
    assert spec_plugin_problems(_spec(vlm=replay, curriculum=semantic), Registry(), build=True) == []
    geometric = [{"name": "g", "steps": 5, "weights": {"geometric": 1.0}}]
    assert spec_plugin_problems(_spec(vlm=vlm, curriculum=geometric), Registry(), build=True) == []
