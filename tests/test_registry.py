"""The registry against semx's own installed distribution: found, missing, wrong protocol."""

from typing import ClassVar

import pytest
from pydantic import BaseModel

from semx.errors import PluginError, PluginNotFoundError, SpecError
from semx.protocols import LayerOutput
from semx.registry import KINDS, Registry, protocol_problems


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
    assert KINDS == ("scene", "reward_layer", "detector", "vlm_backend")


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
    pyproject = Path(__file__).resolve().parents[1] / "plugins" / folder / "pyproject.toml"
    assert f"\n{name} = " in pyproject.read_text()  # the hint names the distribution that provides it


def test_no_install_hint_for_a_plugin_that_does_not_ship_here():
    with pytest.raises(PluginNotFoundError) as info:
        Registry(entry_points=[]).load("detector", "grounding-dino")
    assert "pip install" not in str(info.value)
