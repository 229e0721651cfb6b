"""The ``floor`` layer: new floor cells of the agent's own map (depth and pose only), which is
what the coverage metric counts."""

from __future__ import annotations

import numpy as np
import pytest

from semx.env import make_env, unwrap_env
from semx.evaluation.metrics import CoverageGrid
from semx.protocols import Action, PluginContext, StepContext
from semx.rewards.floor import FloorLayer
from semx.spec import spec_from_mapping
from tests.helpers.specs import tiny_spec


def _env(tmp_path):
    data = tiny_spec()
    data["scene"] = {"plugin": "rooms", "scenes": "val"}
    data["env"].update(width=96, height=72, max_steps=200)
    data["reward"]["layers"] = [{"name": "floor"}]
    data["curriculum"][0]["weights"] = {"floor": 1.0}
    return make_env(spec_from_mapping(data), str(tmp_path))


def _one_hot(a: Action) -> np.ndarray:
    v = np.full(4, -1.0, np.float32)
    v[int(a)] = 1.0
    return v


def test_the_layer_pays_new_floor_and_agrees_with_the_coverage_metric(tmp_path):
    env = _env(tmp_path)
    env.reset(seed=3)
    base = unwrap_env(env)
    grid = CoverageGrid(base.scene.top_down(cell_size=0.1), 3.0)
    rng = np.random.default_rng(0)
    paid = []
    seen = 0.0
    for _ in range(60):
        a = Action(int(rng.choice([0, 1, 1, 1, 2, 3])))
        _, _, _, _, info = env.step(_one_hot(a))
        if a != Action.QUERY:
            grid.observe(base.last_frame, base.camera)
        term = info["reward_terms"]["floor"]
        metrics = info["reward_metrics"]
        paid.append(term)
        assert term == pytest.approx(metrics["floor/new_m2"])  # normalizer 100 cells of 0.01 m²: 1 per m²
        if a == Action.QUERY:
            assert term == 0.0
        seen = metrics["floor/seen_m2"]
    assert sum(paid) == pytest.approx(seen)
    assert sum(p > 0 for p in paid) >= 10
    # the own map's seen floor is the metric's seen floor, binned on a grid of another origin;
    # coverage then counts the reachable part of it only (where the agent could stand)
    metric_seen = float(grid.seen.sum()) * grid.cell_area
    assert metric_seen > 2.0
    assert metric_seen * 0.9 <= seen <= metric_seen * 1.2
    assert grid.explored_m2() < seen
    env.close()


def test_a_second_identical_turn_pays_nothing(tmp_path):
    env = _env(tmp_path)
    env.reset(seed=5)
    base = unwrap_env(env)
    frames = []
    for _ in range(12):  # a full turn at 30°
        env.step(_one_hot(Action.ROTATE_LEFT))
        frames.append(base.last_frame)
    layer = FloorLayer(FloorLayer.Params(), PluginContext(camera=base.camera))
    first = [layer.score(StepContext(frame=f, action=Action.ROTATE_LEFT, t=i)).value for i, f in enumerate(frames)]
    again = [layer.score(StepContext(frame=f, action=Action.ROTATE_LEFT, t=i)).value for i, f in enumerate(frames)]
    assert sum(first) > 1.0 and sum(again) == 0.0
    layer.reset()
    assert layer.score(StepContext(frame=frames[0], action=Action.ROTATE_LEFT, t=0)).value == first[0]
    env.close()


def test_the_layer_passes_the_plugin_conformance_check():
    from semx.protocols import CameraIntrinsics
    from semx.testing import check_reward_layer, make_step

    layer = FloorLayer(FloorLayer.Params(), PluginContext(camera=CameraIntrinsics(64, 48, 90.0)))
    check_reward_layer(layer, [make_step(t=i, seed=i) for i in range(5)])
