"""The parts that make learning work: the agent's own map in the state, instance novelty, views
that cannot be farmed, a calibrated oracle, per-phase R_C and exploration, query detections."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semx.env import ExploreEnv, make_env
from semx.perception.egomap import EGOMAP_SIZE, SECTORS, EgoMap
from semx.protocols import Action, CameraIntrinsics, Detection, Pose, VlmResult
from semx.rewards.objects import ObjectsLayer
from semx.rewards.semantic import SemanticLayer
from semx.testing import make_frame, make_step


def one_hot(a: int) -> np.ndarray:
    v = np.full(4, -1.0, dtype=np.float32)
    v[a] = 1.0
    return v


# -- the agent's own map ----------------------------------------------------------------------


def test_observe_map_appends_egomap_features_in_unit_range(tiny_spec_dict):
    tiny_spec_dict["env"]["observe_map"] = True
    env = make_env(tiny_spec_dict)  # the bare ExploreEnv under the wrapper the spec turns on
    obs, _ = env.reset(seed=1)
    assert obs.shape == (16 + EGOMAP_SIZE,) and env.observation_space.contains(obs)
    for a in (Action.ROTATE_LEFT, Action.MOVE_FORWARD, Action.QUERY, Action.ROTATE_RIGHT):
        obs, *_ = env.step(one_hot(int(a)))
        assert env.observation_space.contains(obs)
    env.close()


CAM = CameraIntrinsics(width=64, height=48, fov_deg=90.0, height_m=1.5)


def floor_frame(pose: Pose, wall_m: float | None = None):
    """An empty floor seen from 1.5 m (the sky beyond the far plane), or a wall at ``wall_m``."""
    import dataclasses

    h, w = 48, 64
    fy = (h / 2) / math.tan(math.radians(45.0))
    v = np.arange(h, dtype=np.float32)[:, None] - (h - 1) / 2
    with np.errstate(divide="ignore"):
        floor = np.where(v > 0, CAM.height_m * fy / np.maximum(v, 1e-6), CAM.far * 2)
    depth = np.tile(floor, (1, w)).astype(np.float32)
    if wall_m is not None:
        depth = np.minimum(depth, wall_m)
    return dataclasses.replace(make_frame(width=w, height=h, pose=pose), depth=depth, camera=CAM)


def test_frontier_sectors_turn_with_the_heading():
    """The map is fixed in the world: turning left by 90° moves every sector's value two sectors
    clockwise. What was ahead (the edge of the blind zone at the feet) is now on the right."""
    ego = EgoMap(CAM, step_size_m=0.25)
    f0 = ego.reset(floor_frame(Pose(0.0, 0.0, 0.0)))
    assert f0[0] > 0 and f0[4] == 0.0  # frontier ahead, none behind
    turned = ego.features(Pose(0.0, 0.0, math.pi / 2))
    for k in range(SECTORS):
        assert turned[(k - 2) % SECTORS] == pytest.approx(f0[k])
    assert np.all(f0[SECTORS:2 * SECTORS] == 1.0)  # nothing occupied on an empty floor
    walled = EgoMap(CAM, step_size_m=0.25).reset(floor_frame(Pose(0.0, 0.0, 0.0), wall_m=2.0))
    assert walled[SECTORS] == pytest.approx(2.0 / 3.0, abs=0.05)  # the wall 2 m ahead, radius 3 m


def test_a_blocked_move_is_remembered_as_an_obstacle_ahead():
    ego = EgoMap(CAM, step_size_m=0.25)
    frame = floor_frame(Pose(0.0, 0.0, 0.0))
    before = ego.reset(frame)
    assert before[SECTORS] == 1.0  # nothing remembered ahead
    after = ego.update(frame, moved=False, collided=True)
    assert after[SECTORS] < 0.2  # the cell 0.325 m ahead is occupied now
    assert after[SECTORS + 4] == 1.0  # and nothing behind


def test_visits_count_returns_to_the_same_cell():
    ego = EgoMap(CAM, step_size_m=0.25)
    frame = floor_frame(Pose(0.0, 0.0, 0.0))
    assert ego.reset(frame)[-1] == 0.0
    for _ in range(4):
        last = ego.update(frame)
    assert last[-1] == 1.0  # 5 visits: saturated


# -- reward layers ----------------------------------------------------------------------------


def _dets(*pairs):
    return [Detection(label=label, confidence=0.9, bbox=(0, 0, 1, 1), instance_id=i) for label, i in pairs]


def test_objects_instances_counts_a_second_chair_classes_does_not():
    classes = ObjectsLayer(ObjectsLayer.Params(n_max=5))
    inst = ObjectsLayer(ObjectsLayer.Params(n_max=5, count="instances"))
    first, second = _dets(("chair", 1), ("table", 2)), _dets(("chair", 3), ("table", 2))
    assert classes.score(make_step(detections=first)).value == 2.0
    assert classes.score(make_step(detections=second)).value == 0.0
    assert inst.score(make_step(detections=first)).value == 2.0
    out = inst.score(make_step(detections=second))
    assert out.value == 1.0 and out.metrics["new_instances"] == 1.0


def _query(score: float, pose: Pose, prev=Action.ROTATE_LEFT):
    frame = make_frame(pose=pose)
    return make_step(frame=frame, action=Action.QUERY, vlm=VlmResult(ok=True, score=score), previous_action=prev)


def test_a_repeated_view_cannot_earn_but_a_new_view_can():
    cell_only = SemanticLayer(SemanticLayer.Params())  # default: the floor cell is the view
    spot = Pose(1.0, 1.0, 0.0)
    assert cell_only.score(_query(0.9, spot)).value == 1.0
    assert cell_only.score(_query(0.9, Pose(1.0, 1.0, math.radians(90)))).value == 0.0  # turned on the spot
    assert cell_only.score(_query(0.9, Pose(3.0, 1.0, 0.0))).value == 1.0  # moved
    layer = SemanticLayer(SemanticLayer.Params(view_deg=30.0))
    here = Pose(1.0, 1.0, 0.0)
    assert layer.score(_query(0.9, here)).value == 1.0
    again = layer.score(_query(0.9, here))
    assert again.value == 0.0 and again.metrics["repeat"] == 1.0
    assert layer.score(_query(-0.9, here)).value == -1.0  # a repeat can still lose
    assert layer.score(_query(0.9, Pose(1.0, 1.0, math.radians(90)))).value == 1.0  # turned: new view
    assert layer.score(_query(0.9, Pose(3.0, 1.0, 0.0))).value == 1.0  # moved: new view
    paid = SemanticLayer(SemanticLayer.Params(repeats="pay"))
    assert [paid.score(_query(0.9, here)).value for _ in range(2)] == [1.0, 1.0]
    layer.reset()
    assert layer.score(_query(0.9, here)).value == 1.0


# -- the oracle's calibration -----------------------------------------------------------------


def test_oracle_calibration_maps_low_center_high_to_minus_one_zero_plus_one():
    from semx.vlm.scene_oracle import SceneOracleBackend

    p = SceneOracleBackend.Params(raw_low=0.1, center=0.2, raw_high=0.6)
    o = SceneOracleBackend(p)
    assert [o.calibrate(x) for x in (0.0, 0.1, 0.15, 0.2, 0.4, 0.6, 1.0)] == pytest.approx(
        [-1.0, -1.0, -0.5, 0.0, 0.5, 1.0, 1.0])
    with pytest.raises(ValueError, match="raw_low < center < raw_high"):
        SceneOracleBackend.Params(raw_low=0.3, center=0.2, raw_high=0.6)


# -- the env and the trainer ------------------------------------------------------------------


def OnStep(fn):
    """A training callback that calls ``fn(event)`` after every step."""
    from semx.training.events import Callback

    class _OnStep(Callback):
        def on_step(self, trainer, event):
            fn(event)
            return True

    return _OnStep()


def test_a_query_keeps_the_detections_of_the_frame_it_shows(tiny_spec_dict):
    """A noisy detector run again on the unchanged frame would pay the objects layer for asking."""
    tiny_spec_dict["reward"] = {"layers": [{"name": "objects", "params": {"count": "instances"}}]}
    tiny_spec_dict["curriculum"] = [{"name": "only", "weights": {"objects": 1.0}, "steps": 10}]
    tiny_spec_dict["detector"] = {"plugin": "oracle-seg", "params": {"noise_std": 0.5}}
    env = ExploreEnv(tiny_spec_dict)
    env.reset(seed=3)
    paid = []
    for t in range(30):
        _, _, _, _, info = env.step(one_hot(int(Action.ROTATE_LEFT) if t % 3 == 0 else int(Action.QUERY)))
        if info["action"] == int(Action.QUERY):
            paid.append(info["reward_terms"]["objects"])
    env.close()
    assert paid and max(paid) == 0.0


def test_phase_collision_penalty_reaches_the_env_and_the_relabelled_buffer(tiny_quickstart, tmp_path):
    from semx.spec import load_spec
    from semx.training.trainer import Trainer

    spec = load_spec(tiny_quickstart(tmp_path, steps=30), ["curriculum.1.collision_penalty=-0.25",
                                                          "curriculum.2.collision_penalty=-0.25"])
    assert [spec.phase_collision_penalty(i) for i in range(3)] == [-1.0, -0.25, -0.25]
    seen: dict[int, set[float]] = {}

    def watch(event):
        if event.result.collided:
            seen.setdefault(event.phase_index, set()).add(event.result.reward)

    trainer = Trainer(spec, callbacks=[OnStep(watch)])
    try:
        trainer.run()
        n = trainer.buffer.size
        collided = trainer.buffer.collided[:n].astype(bool)
        assert collided.any()
        assert np.all(trainer.buffer.rewards[:n][collided] == -0.25)  # relabelled with phase 3's R_C
    finally:
        trainer.close()
    assert seen.get(0, {-1.0}) == {-1.0}
    assert seen.get(1, {-0.25}) | seen.get(2, {-0.25}) == {-0.25}


def test_phase_schedule_restarts_exploration_noise(tiny_quickstart, tmp_path):
    from semx.spec import load_spec
    from semx.training.trainer import Trainer

    sigmas: dict[str, list[tuple[int, float]]] = {}
    for schedule in ("run", "phase"):
        spec = load_spec(tiny_quickstart(tmp_path, steps=20), [f"agent.noise.schedule={schedule}",
                                                               "agent.noise.decay_steps=20"])
        got = sigmas.setdefault(schedule, [])

        def watch(event, got=got):
            if event.phase_step == 1:
                got.append((event.phase_index, event.noise_scale))

        trainer = Trainer(spec, callbacks=[OnStep(watch)])
        try:
            trainer.run()
        finally:
            trainer.close()
    start = spec.agent.noise.sigma
    assert [s for _, s in sigmas["phase"]] == pytest.approx([start] * 3, rel=0.1)
    assert sigmas["run"][2][1] == pytest.approx(spec.agent.noise.sigma_final)


def test_evaluation_records_count_actions(tiny_spec):
    from semx.evaluation.evaluator import evaluate

    result = evaluate(tiny_spec, baselines=["random"], scenes="train", episodes=1, steps=12, seed=5)
    for r in result.records:
        assert sum(r.actions) == r.steps == 12
