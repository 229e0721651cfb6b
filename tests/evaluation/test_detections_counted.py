"""``eval.detections: every_step`` measures a policy alike under any spec: the evaluator's own
detector counts each new frame, whether or not the env ran its detector for its reward."""

from __future__ import annotations

from semx.evaluation.evaluator import evaluate
from semx.spec import spec_from_mapping
from tests.helpers.specs import boxes_scene

TIMING = {"wall_s", "steps_per_s"}


def _spec(weighted_objects: bool):
    phases = [{"name": "geometric", "weights": {"geometric": 1.0}, "steps": 10}]
    if weighted_objects:  # a later phase weights the objects layer: with relabel, the env detects in every phase
        phases.append({"name": "object-aware", "weights": {"geometric": 0.25, "objects": 0.75}, "steps": 10})
    return spec_from_mapping({
        "seed": 3, "scene": boxes_scene(),
        "env": {"width": 32, "height": 24, "state_size": 8, "max_steps": 40},
        "reward": {"layers": [{"name": "geometric"}, {"name": "objects"}]},
        "curriculum": phases,
        "eval": {"scenes": "test", "episodes": 2, "max_steps": 40, "workers": 0},
    })


def _records(spec):
    result = evaluate(spec, baselines=["random"])
    return [{k: v for k, v in vars(r).items() if k not in TIMING} for r in result.records]


def test_a_policy_s_detections_are_counted_alike_whatever_the_env_detected_for_its_reward():
    plain, with_objects = _records(_spec(False)), _records(_spec(True))
    assert plain == with_objects
    assert all(r["detector_frames"] == 40 for r in plain)
    assert sum(r["tdo"] for r in plain) > 0
    # random bumps into the boxes: those blocked moves repeat the frame before and count nothing
    assert sum(r["collisions"] for r in plain) > 0
    for r in plain:
        moved = {t for t, _ in r["detect_steps"]}
        assert len(moved) <= 40 - r["collisions"] - r["actions"][3]


def test_records_counted_the_old_way_are_not_merged_with_new_ones(tmp_path):
    import json

    from semx.evaluation.outputs import PROTOCOL_FILE, RECORDS_FILE, merge_previous
    from semx.evaluation.tables import write_records

    spec = _spec(False)
    result = evaluate(spec, baselines=["random"])
    old_plan = {k: v for k, v in result.plan.to_json().items() if k != "counting"}  # a protocol.json before it
    (tmp_path / PROTOCOL_FILE).write_text(json.dumps(old_plan))
    old = [type(r)(**{**vars(r), "label": "frontier"}) for r in result.records]
    write_records(tmp_path / RECORDS_FILE, old)
    assert [r.label for r in merge_previous(tmp_path, result)] == ["random"] * len(result.records)
    (tmp_path / PROTOCOL_FILE).write_text(json.dumps(result.plan.to_json()))  # the same counting: merged
    assert {r.label for r in merge_previous(tmp_path, result)} == {"random", "frontier"}
