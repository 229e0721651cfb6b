"""Per-step work the method does not need is skipped, and skipping it changes nothing that is read.

* The segmentation channel is rendered only while a detector or a VLM can read it (or the
  evaluator measures detections); RGB and depth are the same either way.
* A reward layer that no phase weights is not scored at all.
"""

from __future__ import annotations

import numpy as np
import pytest

from semx.composition import run_detects_always
from semx.env import ExploreEnv, make_env
from semx.evaluation.evaluator import evaluate
from semx.protocols import Action
from semx.rewards.stack import RewardStack
from semx.spec import spec_from_mapping


def one_hot(a: int) -> np.ndarray:
    v = np.full(4, -1.0, dtype=np.float32)
    v[a] = 1.0
    return v


def _two_phases(spec: dict, relabel: str) -> dict:
    spec["reward"] = {"layers": [{"name": "geometric", "params": {"detector": "fast"}}, {"name": "objects"}]}
    spec["curriculum"] = [
        {"name": "geometric", "weights": {"geometric": 1.0}, "steps": 10},
        {"name": "object-aware", "weights": {"geometric": 0.25, "objects": 0.75}, "steps": 10},
    ]
    spec["agent"] = {"relabel": relabel}
    return spec


def _turn(env: ExploreEnv, n: int = 12) -> list[dict]:
    return [env.step(one_hot(Action.ROTATE_LEFT))[4] for _ in range(n)]


def test_a_geometry_only_phase_renders_no_segmentation_and_the_same_rgb_and_depth(tiny_spec_dict):
    env = ExploreEnv(_two_phases(tiny_spec_dict, "keep"))
    assert not env.segmentation_needed and env.scene.segmentation is False
    env.reset(seed=3)
    seen_objects = False
    for _ in range(12):
        env.step(one_hot(Action.ROTATE_LEFT))
        frame = env.last_frame
        assert frame.objects == [] and (frame.seg == -1).all()
        # the same pose rendered with the channel on gives the very same images
        env.scene.segmentation = True
        full = env.scene.render_pose(frame.pose)
        env.scene.segmentation = False
        assert np.array_equal(full.rgb, frame.rgb) and np.array_equal(full.depth, frame.depth)
        seen_objects |= bool(full.objects)
    assert seen_objects  # the turn did face objects: an empty list above is the switch, not the view
    # the phase that weights the objects layer needs the detector, so the channel comes back
    env.set_phase({"geometric": 0.25, "objects": 0.75})
    assert env.segmentation_needed and env.scene.segmentation is True
    frames = []
    for _ in range(12):
        info = env.step(one_hot(Action.ROTATE_LEFT))[4]
        frames.append((info, env.last_frame))
    assert any(info["detections"] for info, _ in frames)
    assert any(frame.objects and (frame.seg >= 0).any() for _, frame in frames)
    env.close()


def test_relabelled_runs_need_the_segmentation_in_every_phase(tiny_spec_dict):
    spec = spec_from_mapping(_two_phases(tiny_spec_dict, "relabel"))
    env = make_env(spec, detect_always=run_detects_always(spec))  # a run's env, as its trainer builds it
    assert env.segmentation_needed and env.scene.segmentation is True
    env.reset(seed=3)
    infos = _turn(env)
    assert all(info["detector_ran"] for info in infos) and sum(i["reward_terms"]["objects"] for i in infos) > 0
    env.close()


def test_evaluation_measures_detections_of_a_geometry_only_run(tiny_spec_dict):
    data = _two_phases(tiny_spec_dict, "keep")
    data["curriculum"] = data["curriculum"][:1]
    spec = spec_from_mapping(data)
    env = ExploreEnv(spec)
    assert env.scene.segmentation is False
    result = evaluate(spec, baselines=["random"], scenes="boxes-01", episodes=1, steps=15, env=env)
    assert sum(r.tdo for r in result.records) > 0  # the measuring detector saw the ground truth
    assert env.scene.segmentation is False  # and the env is left as it was
    env.close()


def test_a_layer_no_phase_weights_is_not_scored_until_a_phase_weights_it(tiny_spec_dict):
    tiny_spec_dict["reward"] = {"layers": [{"name": "geometric", "params": {"detector": "fast"}}, {"name": "objects"}]}
    tiny_spec_dict["curriculum"] = [{"name": "objects", "weights": {"objects": 1.0}, "steps": 10}]
    env = ExploreEnv(tiny_spec_dict)
    assert env.stack.idle == {"geometric"}
    env.reset(seed=3)
    info = env.step(one_hot(Action.ROTATE_LEFT))[4]
    assert info["reward_terms"]["geometric"] == 0.0
    assert not any(k.startswith("geometric/") for k in info["reward_metrics"])
    assert "objects/new" in info["reward_metrics"] or any(k.startswith("objects/") for k in info["reward_metrics"])
    env.set_phase({"geometric": 1.0, "objects": 1.0})
    assert env.stack.idle == frozenset()
    env.reset(seed=3)
    info = env.step(one_hot(Action.ROTATE_LEFT))[4]
    assert info["reward_metrics"]["geometric/keypoints"] > 0 and info["reward_terms"]["geometric"] > 0
    env.close()


def test_set_idle_keeps_weighted_layers_and_refuses_unknown_ones():
    class Const:
        requires = frozenset()

        def reset(self):
            pass

        def score(self, step):
            from semx.protocols import LayerOutput

            return LayerOutput(value=1.0)

    stack = RewardStack({"a": Const(), "b": Const()}, weights={"a": 1.0})
    stack.set_idle(["a", "b"])
    assert stack.idle == {"b"}  # a weighted layer is never idle
    with pytest.raises(KeyError, match="c"):
        stack.set_idle(["c"])
