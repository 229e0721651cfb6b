"""Plugin params follow the run spec's rules: generated from every installed plugin's ``Params``.

For each plugin (semx's built-ins and the example distributions under ``plugins/``), every
numeric field is given ``true`` and every string field a string one character over its bound;
``semx validate`` must refuse each spec with exit code 2 and a one-line ``file: path: message``
naming the field, and no traceback.
"""

from __future__ import annotations

import re
import types
import typing
from pathlib import Path

import pytest
import yaml
from pydantic import BaseModel
from typer.testing import CliRunner

from semx.cli import app
from semx.registry import Registry
from semx.spec import MAX_PARAM_STRING, PluginParams
from tests.helpers.specs import boxes_scene, tiny_env

runner = CliRunner()

#: params a plugin needs before any other field is looked at (a model validator in mode "before")
REQUIRED = {("detector", "yolo-world"): {"weights": "yolov8s-worldv2.pt"}}


def _plugins() -> list[tuple[str, str, type[BaseModel]]]:
    reg = Registry()
    return [(i.kind, i.name, reg.load(i.kind, i.name).Params) for i in reg.available()]


PLUGINS = _plugins()


def _leaf(annotation: typing.Any) -> typing.Any:
    """The type inside Annotated and Optional (``float | None`` → float)."""
    while True:
        origin = typing.get_origin(annotation)
        if origin is typing.Annotated:
            annotation = typing.get_args(annotation)[0]
            continue
        if origin in (typing.Union, types.UnionType):
            rest = [a for a in typing.get_args(annotation) if a is not type(None)]
            if len(rest) == 1:
                annotation = rest[0]
                continue
        return annotation


def _max_length(field: typing.Any) -> int:
    bounds = [m.max_length for m in field.metadata if getattr(m, "max_length", None) is not None]
    return bounds[0] if bounds else MAX_PARAM_STRING


def _cases() -> list[tuple[str, str, str, typing.Any]]:
    """``(kind, plugin, field, bad value)``: true for every number, an over-long string for every string."""
    out = []
    for kind, name, params in PLUGINS:
        for field_name, field in params.model_fields.items():
            leaf = _leaf(field.annotation)
            if leaf in (int, float):
                out.append((kind, name, field_name, True))
            elif leaf is str or typing.get_origin(leaf) is typing.Literal:
                out.append((kind, name, field_name, "x" * (_max_length(field) + 1)))
    return out


CASES = _cases()


def _spec(kind: str, name: str, params: dict) -> dict:
    """A small valid spec that hands ``params`` to plugin ``name`` of ``kind``."""
    spec: dict = {
        "scene": boxes_scene(scenes=None),
        "env": tiny_env(),
        "reward": {"layers": [{"name": "geometric"}]},
        "curriculum": [{"name": "p1", "steps": 10, "weights": {"geometric": 1.0}}],
        "eval": {"episodes": 1, "baselines": [{"name": "random"}]},
    }
    if kind == "scene":
        spec["scene"] = {"plugin": name, "params": params}
    elif kind == "reward_layer":
        spec["reward"]["layers"].append({"name": "under_test", "plugin": name, "params": params})
    elif kind == "detector":
        spec["detector"] = {"plugin": name, "params": params}
    elif kind == "vlm_backend":
        spec["vlm"] = {"plugin": name, "params": params}
    else:
        spec["eval"]["baselines"].append({"name": name, "params": params})
    return spec


def test_every_plugin_params_model_is_a_plugin_params():
    loose = [f"{kind} {name}: {params.__name__}" for kind, name, params in PLUGINS if not issubclass(params, PluginParams)]
    assert loose == []
    names = {name for _, name, _ in PLUGINS}
    assert {"rooms", "test-boxes", "geometric", "oracle-seg", "openai", "frontier", "nbv", "random"} <= names


def test_the_cases_cover_numbers_and_strings():
    assert sum(1 for c in CASES if c[3] is True) > 100
    assert {(c[1], c[2]) for c in CASES if isinstance(c[3], str)} >= {("openai", "model"), ("rooms", "renderer")}


@pytest.mark.parametrize(("kind", "name", "field", "value"), CASES,
                         ids=[f"{c[1]}.{c[2]}" for c in CASES])
def test_validate_refuses_a_bad_param_naming_its_field(tmp_path: Path, kind, name, field, value):
    path = tmp_path / "spec.yaml"
    params = {**REQUIRED.get((kind, name), {}), field: value}
    path.write_text(yaml.safe_dump(_spec(kind, name, params), sort_keys=False, width=10**9), encoding="utf-8")
    result = runner.invoke(app, ["validate", str(path), "--no-plugins"])
    assert result.exit_code == 0, result.output  # the spec itself is valid: the plugin's Params refuse it
    result = runner.invoke(app, ["validate", str(path)])
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert "Traceback" not in result.output
    lines = result.stderr.splitlines()
    assert lines and all(line.startswith(f"{path}: ") for line in lines), lines
    pattern = re.compile(rf"^{re.escape(str(path))}: \S*\b{field}: .*\(plugin {kind} '{name}'\)$")
    assert any(pattern.match(line) for line in lines), lines
