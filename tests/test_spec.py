"""Run specs: valid, invalid (every problem with its path), round trip, overrides, docs."""

from pathlib import Path

import pytest
import yaml

from semx.errors import SpecError
from semx.spec import RunSpec, dump_spec, json_schema, load_spec, spec_from_mapping

ROOT = Path(__file__).resolve().parents[1]


def write(tmp_path, data, name="spec.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return path


def paths_of(err: SpecError) -> list[str]:
    return [p.path for p in err.problems]


def test_empty_spec_is_the_paper_default(tmp_path):
    spec = load_spec(write(tmp_path, ""))
    assert spec == RunSpec()
    assert (spec.env.width, spec.env.height, spec.env.state_size) == (640, 480, 128)
    assert [p.weights for p in spec.curriculum] == [
        {"geometric": 1.0},
        {"geometric": 0.25, "objects": 0.75},
        {"geometric": 0.25, "objects": 0.75, "semantic": 2.0},
    ]


def test_round_trip_is_exact(tmp_path):
    spec = spec_from_mapping({"seed": 7, "env": {"width": 96, "height": 72, "state_size": 37},
                              "agent": {"actor_hidden": [32]}})
    out = tmp_path / "resolved.yaml"
    dump_spec(spec, out)
    again = load_spec(out)
    assert again == spec
    assert again.spec_hash() == spec.spec_hash()
    assert again.spec_hash() != RunSpec().spec_hash()


def test_every_problem_is_reported_with_its_path(tmp_path):
    path = write(tmp_path, {
        "agnet": {},  # unknown key at the top
        "env": {"width": 0, "renderer": "opengl"},  # out of range, bad choice
        "agent": {"batch_size": "many", "gamma": 1.5},  # wrong type, out of range
        "curriculum": [{"name": "p1", "steps": -5}],  # negative budget
    })
    with pytest.raises(SpecError) as info:
        load_spec(path)
    got = paths_of(info.value)
    for expected in ("agnet", "env.width", "env.renderer", "agent.batch_size", "agent.gamma", "curriculum[0].steps"):
        assert expected in got, (expected, got)
    assert all(line.startswith(f"{path}: ") for line in info.value.lines())
    assert any("unknown field" in line for line in info.value.lines())


def test_cross_field_weight_for_unconfigured_layer(tmp_path):
    path = write(tmp_path, {
        "reward": {"layers": [{"name": "geometric"}]},
        "curriculum": [{"name": "a", "steps": 10, "weights": {"geometric": 1.0, "objets": 0.5}}],
    })
    with pytest.raises(SpecError) as info:
        load_spec(path)
    (problem,) = info.value.problems
    assert problem.path == "curriculum[0].weights.objets"
    assert "no reward layer named 'objets'" in problem.message


def test_cross_field_hint_for_a_typo():
    with pytest.raises(SpecError) as info:
        spec_from_mapping({"curriculum": [{"name": "a", "steps": 10, "weights": {"geometrc": 1.0}}]})
    assert "did you mean 'geometric'" in info.value.problems[0].message


def test_duplicate_names_are_rejected():
    with pytest.raises(SpecError) as info:
        spec_from_mapping({
            "reward": {"layers": [{"name": "geometric"}, {"name": "geometric"}]},
            "curriculum": [{"name": "a", "steps": 1}, {"name": "a", "steps": 1}],
        })
    text = " ".join(info.value.lines())
    assert "reward: layer names must be unique" in text


def test_state_size_cannot_exceed_width():
    with pytest.raises(SpecError) as info:
        spec_from_mapping({"env": {"width": 32, "height": 24, "state_size": 64}})
    assert info.value.problems[0].path == "env"
    assert "state_size (64)" in info.value.problems[0].message


def test_plugin_params_travel_as_plain_mappings():
    spec = spec_from_mapping({"detector": {"plugin": "yolo-world", "params": {"weights": "/x.pt", "anything": 1}}})
    assert spec.detector.params == {"weights": "/x.pt", "anything": 1}


def test_invalid_yaml_names_the_line(tmp_path):
    path = write(tmp_path, "env:\n  width: [1, 2\n")
    with pytest.raises(SpecError) as info:
        load_spec(path)
    assert "invalid YAML" in info.value.lines()[0] and "line" in info.value.lines()[0]


def test_top_level_must_be_a_mapping(tmp_path):
    with pytest.raises(SpecError, match="mapping"):
        load_spec(write(tmp_path, "- 1\n- 2\n"))


def test_missing_file(tmp_path):
    with pytest.raises(SpecError, match="no such file"):
        load_spec(tmp_path / "nope.yaml")


def test_overrides_apply_and_validate(tmp_path):
    path = write(tmp_path, {"env": {"width": 96, "height": 72}})
    spec = load_spec(path, ["agent.batch_size=16", "env.state_size=37", "curriculum.0.steps=99"])
    assert (spec.agent.batch_size, spec.env.state_size, spec.curriculum[0].steps) == (16, 37, 99)
    with pytest.raises(SpecError) as info:
        load_spec(path, ["agent.batch_size=0", "env.state_size=37"])
    assert paths_of(info.value) == ["agent.batch_size"]
    with pytest.raises(SpecError) as info:
        load_spec(path)  # the file alone: 128 depth values do not fit in 96 columns
    assert paths_of(info.value) == ["env"]
    with pytest.raises(SpecError, match="KEY.PATH=VALUE"):
        load_spec(path, ["agent.batch_size"])


def test_every_field_has_a_description():
    missing = []

    def walk(model, prefix):
        for name, field in model.model_fields.items():
            if not field.description:
                missing.append(f"{prefix}{name}")
    from semx.specdoc import _models

    seen = []
    _models(RunSpec, "", seen)
    for prefix, model in seen:
        walk(model, prefix + "." if prefix else "")
    assert missing == []


def test_schema_forbids_extra_keys():
    schema = json_schema()
    assert schema["additionalProperties"] is False
    assert schema["$defs"]["AgentSpec"]["additionalProperties"] is False


def test_docs_spec_md_matches_the_models():
    from semx.specdoc import spec_markdown

    on_disk = (ROOT / "docs" / "spec.md").read_text(encoding="utf-8")
    assert on_disk.strip() == spec_markdown().strip(), "regenerate with: semx spec docs -o docs/spec.md"


def test_cross_field_problems_are_reported_with_field_errors(tmp_path):
    path = write(tmp_path, {
        "agent": {"batch_size": 0},
        "curriculum": [{"name": "p1", "steps": 10, "weights": {"geometric": 1.0, "semantc": 1.0}}],
    })
    with pytest.raises(SpecError) as info:
        load_spec(path)
    assert paths_of(info.value) == ["agent.batch_size", "curriculum[0].weights.semantc"]
    assert "did you mean 'semantic'" in info.value.lines()[1]
