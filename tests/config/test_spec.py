"""Run specs: valid, invalid (every problem with its path), round trip, overrides, docs."""

import hashlib
import json
from pathlib import Path

import pytest
import yaml

from semx.errors import SpecError
from semx.spec import RunSpec, dump_spec, json_schema, load_spec, spec_from_mapping
from tests.helpers.specs import boxes_scene, tiny_env

ROOT = Path(__file__).resolve().parents[2]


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


def test_overrides_take_either_path_form_and_merge_mappings(tmp_path):
    path = write(tmp_path, {"agent": {"noise": {"kind": "ou"}}, "scene": {"params": {"renderer": "tiny"}}})
    spec = load_spec(path, ["curriculum[0].steps=7", "curriculum.1.steps=8", "agent.noise={sigma: 0.1}",
                            "scene.params={layout_cache: 4}", "curriculum[2]={steps: 9}"])
    assert [p.steps for p in spec.curriculum] == [7, 8, 9]
    assert spec.curriculum[2].weights["semantic"] == 2.0  # a mapping laid over a phase keeps its other keys
    assert (spec.agent.noise.kind, spec.agent.noise.sigma) == ("ou", 0.1)
    assert spec.scene.params == {"layout_cache": 4}  # a plugin's params are replaced whole


def test_overrides_that_miss_name_the_path(tmp_path):
    from semx.spec import apply_overrides

    with pytest.raises(SpecError) as info:
        load_spec(write(tmp_path, {}), ["curriculum.9.steps=1", "seed.x=1", "=5"])
    assert info.value.lines() == [
        "--set: curriculum.9.steps: curriculum is a list of 3; '9' is not an index into it",
        "--set: seed.x: seed is '0', not a mapping; it cannot hold 'x'",
        "--set: =5: expected KEY.PATH=VALUE",
    ]
    # a mapping that is missing (or null) on the way is created
    assert apply_overrides({"eval": None}, ["eval.episodes=2"], "<spec>") == {"eval": {"episodes": 2}}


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


def test_every_field_says_where_its_default_comes_from():
    """Every leaf field of the spec, nested models included, carries its source: the place in
    the paper that states it, or the reason for the assumption (docs/spec.md shows both)."""
    from semx.specdoc import fields_without_source

    assert fields_without_source() == []


def test_field_source_metadata_is_in_the_schema_not_in_the_spec():
    from semx.spec import EnvSpec, field_source

    width = field_source(EnvSpec.model_fields["width"])
    assert width is not None and width.source == "paper" and width.where and width.unit == "px"
    fov = field_source(EnvSpec.model_fields["fov_deg"])
    assert fov is not None and fov.source == "assumption" and fov.why and fov.unit == "°"
    env_schema = json_schema()["$defs"]["EnvSpec"]["properties"]
    assert env_schema["fov_deg"]["source"] == "assumption" and env_schema["fov_deg"]["unit"] == "°"
    assert "source" not in str(RunSpec().model_dump(mode="json"))


def test_a_source_needs_its_place_or_its_reason():
    from semx.spec import assumed, paper

    with pytest.raises(ValueError):
        paper("")
    with pytest.raises(ValueError):
        assumed("")


def test_env_settings_is_the_env_spec():
    from semx.config.schema import EnvSettings as FromSchema
    from semx.spec import EnvSettings, EnvSpec

    assert EnvSettings is EnvSpec is FromSchema
    assert RunSpec.model_fields["env"].annotation is EnvSpec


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


def test_cross_field_problems_travel_as_structured_problems_not_as_text():
    from pydantic import ValidationError

    from semx.spec import CrossFieldError, FieldProblem

    phases = [{"name": "a", "steps": 1, "weights": {"geometric": 1.0, "x: @y": 1.0}}, {"name": "a", "steps": 1}]
    with pytest.raises(ValidationError) as info:
        RunSpec.model_validate({"curriculum": phases})
    cross = info.value.errors()[0]["ctx"]["error"]
    assert isinstance(cross, CrossFieldError)
    assert all(isinstance(p, FieldProblem) for p in cross.problems)
    # a key with ": " or "@" in it stays in the path (no line is parsed back into a path)
    assert [p.path for p in cross.problems] == ["curriculum[0].weights.x: @y", "curriculum"]
    with pytest.raises(SpecError) as spec_info:
        spec_from_mapping({"curriculum": phases})
    assert [p.path for p in spec_info.value.problems] == ["curriculum[0].weights.x: @y", "curriculum"]


# --------------------------------------------------------------------------------------------
# Strict numbers, bounds and a safe, bounded YAML loader (issue 13)
# --------------------------------------------------------------------------------------------


def problem_lines(tmp_path, text, name="spec.yaml"):
    path = write(tmp_path, text, name)
    with pytest.raises(SpecError) as info:
        load_spec(path)
    return path, info.value


@pytest.mark.parametrize("text, where, words", [
    ("seed: true\n", "seed", "not a boolean (true); true and false are not numbers"),
    ("agent: {noise: {epsilon: true}}\n", "agent.noise.epsilon", "not a boolean (true)"),
    ("agent: {batch_size: '64'}\n", "agent.batch_size", "not the string '64'"),
    ("agent: {batch_size: 64.0}\n", "agent.batch_size", "not 64.0 (write 64)"),
    ("env: {terminate_on_collision: 'yes'}\n", "env.terminate_on_collision", "expected true or false, not the string 'yes'"),
    ("env: {width: 160.5, height: 120, state_size: 16}\n", "env.width", "expected an integer, not 160.5"),
    ("eval: {max_steps: '20'}\n", "eval.max_steps", "expected an integer"),
    ("agent: {actor_lr: '1e-4'}\n", "agent.actor_lr", "expected a number, not the string '1e-4'"),
    ("reward: {layers: [{name: geometric, plugin: 5}]}\n", "reward.layers[0].plugin", "expected a string, not 5"),
])
def test_numbers_and_booleans_are_never_coerced(tmp_path, text, where, words):
    path, err = problem_lines(tmp_path, text)
    line = err.lines()[0]
    assert line.startswith(f"{path}: {where}: ") and words in line, line


def test_a_float_field_takes_an_int_and_yaml_1_2_exponents():
    spec = spec_from_mapping({"agent": {"actor_lr": 1, "gamma": 1}})
    assert spec.agent.actor_lr == 1.0 and isinstance(spec.agent.gamma, float)


def test_exponent_floats_load_and_round_trip(tmp_path):
    spec = load_spec(write(tmp_path, "agent: {actor_lr: 1e-4, critic_lr: 2E-3}\n"))
    assert (spec.agent.actor_lr, spec.agent.critic_lr) == (1e-4, 2e-3)
    odd = spec_from_mapping({"curriculum": [{"name": "1e5", "steps": 3}, {"name": "2024-01-01", "steps": 3}]})
    again = load_spec(write(tmp_path, dump_spec(odd), "dumped.yaml"))  # such names come back quoted
    assert again == odd


@pytest.mark.parametrize("text, where", [
    ("curriculum: [{name: a, steps: 5, weights: {geometric: .nan}}]\n", "curriculum[0].weights.geometric"),
    ("scene: {params: {x: .NaN}}\n", "scene.params.x"),
])
def test_nan_is_never_valid(tmp_path, text, where):
    path, err = problem_lines(tmp_path, text)
    (line,) = err.lines()
    assert line.startswith(f"{path}: {where}: NaN is never a valid value"), line


@pytest.mark.parametrize("text, where", [
    ("reward: {collision_penalty: -.inf}\n", "reward.collision_penalty"),
    ("agent: {gamma: .inf}\n", "agent.gamma"),
    ("curriculum: [{name: a, steps: 5, weights: {geometric: .inf}}]\n", "curriculum[0].weights.geometric"),
])
def test_infinities_are_refused(tmp_path, text, where):
    path, err = problem_lines(tmp_path, text)
    assert err.lines() == [f"{path}: {where}: NaN and infinities are not allowed here"]


@pytest.mark.parametrize("text, where", [
    ("agent: {buffer_size: 1000000000000000000000000000000}\n", "agent.buffer_size"),
    ("agent: {actor_hidden: [1000000000000]}\n", "agent.actor_hidden[0]"),
    ("agent: {critic_hidden: [" + ", ".join(["8"] * 17) + "]}\n", "agent.critic_hidden"),
    ("curriculum: [{name: a, steps: 100000000000}]\n", "curriculum[0].steps"),
    ("agent: {learning_starts: 100000000000, noise: {decay_steps: 100000000000}}\n", "agent.learning_starts"),
    ("train: {checkpoint_every: 100000000000}\n", "train.checkpoint_every"),
    ("eval: {episodes: 100000000000}\n", "eval.episodes"),
    ("eval: {seed: 100000000000}\n", "eval.seed"),
    ("reward: {collision_penalty: -1.0e9}\n", "reward.collision_penalty"),
    ("curriculum: [{name: a, steps: 5, weights: {geometric: 1.0e9}}]\n", "curriculum[0].weights.geometric"),
    ("curriculum: [{name: " + "p" * 101 + ", steps: 5}]\n", "curriculum[0].name"),
    ("scene: {plugin: " + "x" * 201 + "}\n", "scene.plugin"),
])
def test_sizes_that_would_crash_training_are_refused(tmp_path, text, where):
    path, err = problem_lines(tmp_path, text)
    assert err.problems[0].path == where, err.lines()
    assert all(len(line) < 400 for line in err.lines())


def test_every_number_in_the_spec_has_both_bounds():
    """No int or float field is unbounded above or below: a value that validates is a size
    training can hold (new fields too)."""
    import typing

    from semx.specdoc import _models

    def numeric(annotation):
        args = typing.get_args(annotation)
        return annotation in (int, float) or (type(None) in args and any(a in (int, float) for a in args))

    seen = []
    _models(RunSpec, "", seen)
    unbounded = []
    for prefix, model in seen:
        for name, field in model.model_fields.items():
            if not numeric(field.annotation):
                continue
            attrs = {a for m in field.metadata for a in ("ge", "gt", "le", "lt") if getattr(m, a, None) is not None}
            if not ({"le", "lt"} & attrs and {"ge", "gt"} & attrs):
                unbounded.append(f"{prefix}.{name}" if prefix else name)
    assert unbounded == []


def test_duplicate_keys_name_both_lines(tmp_path):
    path, err = problem_lines(tmp_path, "seed: 1\nagent:\n  batch_size: 8\nenv: {}\nagent:\n  gamma: 0.5\n")
    assert err.lines() == [f"{path}: agent: duplicate key 'agent' on lines 2 and 5; a key may appear once"]
    path, err = problem_lines(tmp_path, "env: {width: 96, width: 128}\n")
    assert err.lines() == [f"{path}: env.width: duplicate key 'width' on lines 1 and 1; a key may appear once"]


@pytest.mark.parametrize("text, where, words", [
    ("scene: {params: !!set {a, b}}\n", "scene.params", "explicit YAML tags (!!set)"),
    ("seed: !!int 'zz'\n", "seed", "explicit YAML tags (!!int)"),
    ("seed: !!python/object/apply:os.getpid []\n", "seed", "explicit YAML tags (!!python/object/apply:os.getpid)"),
    ("scene: {params: {x: !!binary aGVsbG8=}}\n", "scene.params.x", "explicit YAML tags (!!binary)"),
    ("scene: {params: {x: !custom 1}}\n", "scene.params.x", "explicit YAML tags (!custom)"),
    ("curriculum: [{name: 2024-01-01, steps: 5}]\n", "curriculum[0].name", "reads as a YAML date/time"),
    ("seed: " + "9" * 5000 + "\n", "seed", "a number of 5000 characters is not accepted"),
    ("seed: 1\n---\nseed: 2\n", "", "a spec file holds one YAML document"),
    ("base: &b {seed: 1}\n<<: *b\n", "", "merge keys (<<) are not supported"),
    ("scene: {params: {[a]: 1}}\n", "scene.params", "a key must be a plain string"),
    ("seed: 0x_\n", "seed", "'0x_' is not a valid number"),
    ("scene: {params: {n: -0b_}}\n", "scene.params.n", "'-0b_' is not a valid number"),
    ("seed: 017\n", "seed", "'017' is octal in YAML 1.1 and decimal in YAML 1.2"),
    ("env: {max_steps: 1:30}\n", "env.max_steps", "'1:30' reads as a YAML 1.1 base-60 number"),
])
def test_only_plain_json_values_are_read(tmp_path, text, where, words):
    path, err = problem_lines(tmp_path, text)
    (problem,) = err.problems
    assert (problem.path, problem.source) == (where, str(path)) and words in problem.message, err.lines()


def test_non_json_yaml_never_builds_python_objects(tmp_path, monkeypatch):
    import os

    called = []
    monkeypatch.setattr(os, "getpid", lambda: called.append(1) or 1)
    problem_lines(tmp_path, "scene: {params: {x: !!python/object/apply:os.getpid []}}\n")
    assert called == []


@pytest.mark.parametrize("text, words", [
    ("scene: {params: {x: " + "[" * 5000 + "]" * 5000 + "}}\n", "nested deeper than 32 levels"),
    ("a:\n" + "".join("  " * i + "-\n" for i in range(1, 100)), "nested deeper than 32 levels"),
    ("scene: {params: &a {x: *a}}\n", "self-referencing alias"),
    ("scene: {params: &a [1, [2, *a]]}\n", "self-referencing alias"),
    ("scene: {params: {x: *nowhere}}\n", "has no anchor"),
    # anchors within the depth limit, an alias nesting them past it
    ("a: &a " + "[" * 20 + "]" * 20 + "\nb: " + "[" * 20 + "*a" + "]" * 20 + "\n", "through alias *a"),
])
def test_deep_and_self_referencing_yaml_is_refused_fast(tmp_path, text, words):
    import time

    t0 = time.process_time()
    _, err = problem_lines(tmp_path, text)
    assert time.process_time() - t0 < 2.0
    assert any(words in line for line in err.lines()), err.lines()


def test_an_alias_bomb_is_refused_without_expanding_it(tmp_path):
    import time

    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 10)]
    text = "\n".join(lines) + "\nscene: {params: {bomb: *a9}}\n"  # 9**10 values if expanded
    t0 = time.process_time()
    path, err = problem_lines(tmp_path, text)
    assert time.process_time() - t0 < 2.0
    (line,) = err.lines()
    assert line.startswith(f"{path}: a4[1]: more than 20000 values (aliases counted at their expanded size)")


def test_aliases_within_the_limits_still_work(tmp_path):
    spec = load_spec(write(tmp_path, "scene: {params: &p {renderer: tiny}, plugin: test-boxes}\n"
                                     "vlm: {params: {copy: *p}}\n"))
    assert spec.vlm.params == {"copy": {"renderer": "tiny"}}


def test_file_size_is_limited(tmp_path):
    from semx.spec import MAX_SPEC_BYTES

    path, err = problem_lines(tmp_path, "# " + "x" * MAX_SPEC_BYTES + "\n")
    assert err.lines() == [f"{path}: larger than 1024 KiB; a spec is a few kB"]


def test_unreadable_paths_are_one_problem_line(tmp_path, monkeypatch):
    long = tmp_path / ("a" * 300 + ".yaml")
    with pytest.raises(SpecError) as info:
        load_spec(long)
    (line,) = info.value.lines()
    assert line.endswith(": cannot read: file name too long") and len(line) < 400

    def denied(self, *a, **k):
        raise PermissionError(13, "Permission denied", str(self))

    path = write(tmp_path, "seed: 1\n")
    monkeypatch.setattr(Path, "exists", denied)  # a folder without search permission
    with pytest.raises(SpecError) as info:
        load_spec(path)
    assert info.value.lines() == [f"{path}: cannot read: Permission denied"]
    monkeypatch.undo()
    bad = write(tmp_path, b"\xff\xfe seed".decode("latin-1"), "latin.yaml")
    bad.write_bytes(b"seed: \xff\n")
    with pytest.raises(SpecError, match="not UTF-8"):
        load_spec(bad)


def test_overrides_use_the_same_loader():
    from semx.spec import apply_overrides

    with pytest.raises(SpecError) as info:
        apply_overrides({}, ["seed=" + "9" * 5000, "agent.gamma=.nan", "x=!!python/name:os.system"], "<spec>")
    assert [p.path for p in info.value.problems] == ["seed", "agent.gamma", "x"]
    assert all(p.source == "--set" for p in info.value.problems)


def test_problem_lines_are_bounded():
    from semx.errors import MAX_PROBLEM_LINES, Problem

    err = SpecError([Problem("f.yaml", f"x[{i}]", "bad") for i in range(200_000)])
    lines = err.lines()
    assert len(lines) == MAX_PROBLEM_LINES + 1 and lines[-1] == f"f.yaml: ... and {200_000 - MAX_PROBLEM_LINES} more problems"
    huge = str(Problem("f" * 10**6, "k" * 10**6, "m" * 10**6))
    assert len(huge) < 1600 and "more characters" in huge


def test_a_spec_semx_cannot_train_is_refused_at_its_field(tmp_path):
    """A discrete action space is an env for other libraries (DQN, PPO); semx's DDPG cannot train it."""
    data = {"env": {"action_space": "discrete"}}
    assert spec_from_mapping(data).env.action_space == "discrete"  # the env itself runs it
    with pytest.raises(SpecError) as info:
        load_spec(write(tmp_path, data))
    assert paths_of(info.value) == ["env.action_space"]
    assert "agent.algo 'ddpg'" in info.value.problems[0].message
    with pytest.raises(SpecError) as info:  # semx's DQN acts through the same vector
        load_spec(write(tmp_path, {**data, "agent": {"algo": "dqn"}}))
    assert paths_of(info.value) == ["env.action_space"] and "agent.algo 'dqn'" in info.value.problems[0].message
    with pytest.raises(SpecError) as info:
        spec_from_mapping(data, run=True)
    assert paths_of(info.value) == ["env.action_space"]


def test_n_step_returns_with_interleaving_env_workers_are_refused_at_n_step(tmp_path):
    """With 2 or more env workers the buffer interleaves episodes, so n-step sums would stop at one step."""
    for workers in (2, "auto"):
        data = {"agent": {"n_step": 3}, "train": {"env_workers": workers}}
        with pytest.raises(SpecError) as info:
            load_spec(write(tmp_path, data))
        assert paths_of(info.value) == ["agent.n_step"] and "interleave" in info.value.problems[0].message
    for ok in ({"agent": {"n_step": 3}, "train": {"env_workers": 1}}, {"agent": {"n_step": 1}, "train": {"env_workers": 4}}):
        assert load_spec(write(tmp_path, ok)).agent.n_step == ok["agent"]["n_step"]


def test_validate_and_resume_refuse_what_the_rules_refuse_with_one_line(tmp_path):
    """A run folder whose saved spec the rules refuse gets the validate message on --resume."""
    from typer.testing import CliRunner

    from semx.cli import app

    runner = CliRunner()
    base = {"scene": boxes_scene(scenes=None),
            "env": tiny_env(),
            "curriculum": [{"name": "p1", "steps": 10, "weights": {"geometric": 1.0}}]}
    cases = {
        "env.action_space": {**base, "env": {**base["env"], "action_space": "discrete"}},
        "scene.params.size_m": {**base, "scene": {"plugin": "test-boxes", "params": {"size_m": True}}},
    }
    for field, data in cases.items():
        run = tmp_path / field
        run.mkdir()
        spec_path = write(run, data)
        for args in (["validate", str(spec_path)], ["train", "--resume", str(run), "--quiet"]):
            result = runner.invoke(app, args)
            assert result.exit_code == 2, (args, result.output)
            lines = result.stderr.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith(f"{spec_path}: {field}: "), (args, lines)
            assert "Traceback" not in result.output


def test_an_option_added_later_keeps_the_hash_at_its_default_and_changes_it_when_set():
    """Fields marked ``added`` (their default is what semx did before them) stay out of the hash
    while at their default, so a grid's finished trials keep their keys when an option arrives."""
    from semx.config.base import hash_view

    spec = RunSpec()
    assert "state_reduction" in spec.model_dump()["env"]
    assert "state_reduction" not in hash_view(spec)["env"]
    def added(model):
        return {name for name, f in type(model).model_fields.items()
                if isinstance(f.json_schema_extra, dict) and f.json_schema_extra.get("added")}

    assert {"state_reduction", "observe_loop", "mask_query"} <= added(spec.env)
    assert "n_step" in added(spec.agent) and "acting" in added(spec.eval)
    dumped = spec.model_dump(mode="json")
    # every top-level section without its added fields (all of them at their defaults here)
    before = json.dumps({k: ({f: x for f, x in v.items() if f not in added(getattr(spec, k))}
                             if isinstance(v, dict) and hasattr(getattr(spec, k), "model_fields") else v)
                         for k, v in dumped.items()}, sort_keys=True)
    assert spec.spec_hash() == hashlib.sha256(before.encode()).hexdigest()[:16]
    changed = spec_from_mapping({"env": {"state_reduction": "obstacles"}})
    assert changed.spec_hash() != spec.spec_hash()
    assert hash_view(changed)["env"]["state_reduction"] == "obstacles"
    # in lists of models too: every phase and layer is walked
    assert len(hash_view(spec)["curriculum"]) == len(spec.curriculum)
