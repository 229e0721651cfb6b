"""Baselines on the real test-boxes scene: the random policy is uniform, the frontier explorer maps
what it sees (its own grid, not the ground truth) and covers more floor than random."""

from __future__ import annotations

import numpy as np
import pytest

from semx.baselines import baseline_context, make_baseline
from semx.baselines.frontier import FREE, OCCUPIED, FrontierPolicy
from semx.baselines.random import RandomPolicy
from semx.errors import PluginNotFoundError
from semx.env import make_env
from semx.evaluation.evaluator import EvalPlan, run_episode
from semx.protocols import Action
from semx.spec import spec_from_mapping

SPEC = {
    "scene": {"plugin": "test-boxes", "scenes": "all", "params": {"renderer": "tiny"}},
    "env": {"width": 64, "height": 48, "state_size": 16, "max_steps": 60},
    "eval": {"visibility_m": 3.0},
}


@pytest.fixture(scope="module")
def env():
    e = make_env(spec_from_mapping(SPEC))
    yield e
    e.close()


def test_random_is_uniform_over_the_four_actions_and_seeded():
    p = RandomPolicy()
    p.reset(3)
    counts = np.bincount([int(p(None, None)) for _ in range(4000)], minlength=4)
    assert counts.min() > 850 and counts.max() < 1150
    p.reset(3)
    a = [p(None, None) for _ in range(20)]
    p.reset(3)
    assert a == [p(None, None) for _ in range(20)]


def test_unknown_baseline_names_close_matches():
    with pytest.raises(PluginNotFoundError, match="frontier"):
        make_baseline("fronteir")


def test_frontier_map_agrees_with_the_ground_truth_it_never_reads(env):
    plan = EvalPlan(["boxes-02"], 1, 60, 11, 3.0)
    policy = FrontierPolicy(ctx=baseline_context(env.camera))
    rec, top = run_episode(env, policy, plan, "boxes-02", 0, "frontier")
    m = policy.map
    assert m is not None
    pad = 4  # cells beyond the map's edge are the walls' far side
    occ_gt = np.pad(np.asarray(top.occupancy, bool), pad, constant_values=True)
    inside_gt = np.pad(np.ones(top.occupancy.shape, bool), pad, constant_values=False)

    def gt_window(rc, margin, grid):
        x, y = m.centre(rc)
        r, c = top.cell_of(x, y)
        r, c, k = r + pad, c + pad, int(round(margin / top.cell_size))
        if not (0 <= r < grid.shape[0] and 0 <= c < grid.shape[1]):
            return np.array([grid is occ_gt])
        return grid[max(0, r - k): r + k + 1, max(0, c - k): c + k + 1]

    free = [tuple(rc) for rc in np.argwhere(m.state == FREE)]
    occupied = [tuple(rc) for rc in np.argwhere(m.state == OCCUPIED)]
    assert len(free) > 200 and len(occupied) > 20
    # every cell it calls free lies in the room; what it calls occupied lies by an obstacle or wall
    assert np.mean([gt_window(rc, 0.0, inside_gt).all() for rc in free]) > 0.97
    assert np.mean([gt_window(rc, 0.3, occ_gt).any() for rc in occupied]) > 0.9
    assert rec.collisions <= 3


def test_frontier_covers_more_floor_than_random_at_equal_steps(env):
    plan = EvalPlan(["boxes-01", "boxes-03"], 2, 60, 5, 3.0)
    cov = {}
    for name in ("random", "frontier"):
        policy = make_baseline(name, ctx=baseline_context(env.camera))
        recs = [run_episode(env, policy, plan, s, e, name)[0] for s in plan.scenes for e in range(plan.episodes)]
        assert all(r.steps == 60 for r in recs)
        cov[name] = float(np.mean([r.coverage for r in recs]))
    assert cov["frontier"] > cov["random"] + 0.05, cov


def test_frontier_starts_by_looking_around(env):
    env.set_phase({"geometric": 1.0}, max_steps=20)
    obs, _ = env.reset(seed=1, options={"scene_id": "boxes-04"})
    p = FrontierPolicy(ctx=baseline_context(env.camera))
    acts = []
    for _ in range(12):
        a = p(obs, env)
        acts.append(a)
        obs, *_ = env.step(int(a) if not hasattr(env.action_space, "low") else np.eye(4, dtype=np.float32)[int(a)])
    assert acts == [Action.ROTATE_LEFT] * 12  # 12 × 30° = one full turn
