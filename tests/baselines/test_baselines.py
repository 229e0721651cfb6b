"""Baselines on the real test-boxes scene: the random policy is uniform, the frontier explorer maps
what it sees (its own grid, not the ground truth), covers more floor than random and is never
stuck, its legacy mode plays the old explorer's actions, nbv plans on its own map only and
covers at least as much as the old frontier, and the privileged tour beats random."""

from __future__ import annotations

import dataclasses
import types

import numpy as np
import pytest

from semx.baselines import baseline_context, make_baseline
from semx.baselines.frontier import FREE, OCCUPIED, FrontierParams, FrontierPolicy
from semx.baselines.nbv import NbvObjectsPolicy, NbvPolicy
from semx.composition import run_detects_always
from semx.evaluation.tables import comparisons, table1, table2
from semx.baselines.privileged import PrivilegedTourPolicy
from semx.baselines.random import RandomPolicy
from semx.errors import PluginNotFoundError, SemxError, SpecError
from semx.env import make_env
from semx.evaluation.evaluator import EvalPlan, run_episode
from semx.protocols import Action
from semx.registry import Registry
from semx.spec import spec_from_mapping
from semx.testing import check_baseline
from tests.helpers.specs import boxes_scene, tiny_env

SPEC = {
    "scene": boxes_scene(scenes="all"),
    "env": tiny_env(max_steps=60),
    "eval": {"visibility_m": 3.0},
}
BOXES = ["boxes-01", "boxes-02", "boxes-03", "boxes-04"]

#: the default frontier's actions on boxes-02, episode 0 of EvalPlan(seed=11), recorded from the
#: explorer as it was before its repairs (commit 70b9b36): legacy mode must play them exactly
LEGACY_BOXES_02 = "000000000000011100000022221000222100020000000122220200122001"


@pytest.fixture(scope="module")
def env():
    spec = spec_from_mapping(SPEC)
    e = make_env(spec, detect_always=run_detects_always(spec))  # as the evaluator builds it
    yield e
    e.close()


def ctx_of(env, steps=60):
    return baseline_context(env.camera, max_steps=steps)


def run(env, policy, scenes, episodes, steps=60, seed=5, label="p"):
    plan = EvalPlan(list(scenes), episodes, steps, seed, 3.0)
    return [run_episode(env, policy, plan, s, e, label)[0] for s in plan.scenes for e in range(episodes)]


class Recorder:
    """A policy wrapper that keeps the actions it played."""

    def __init__(self, policy):
        self.policy, self.name, self.actions = policy, policy.name, []

    def reset(self, seed):
        self.actions = []
        self.policy.reset(seed)

    def __call__(self, obs, env):
        a = self.policy(obs, env)
        self.actions.append(int(a))
        return a


class Blindfolded:
    """Calls the policy with an env that has nothing but ``last_frame``, a frame without the
    segmentation channel or ground-truth objects, while the scene's top-down map raises."""

    def __init__(self, policy):
        self.policy, self.name = policy, policy.name

    def reset(self, seed):
        self.policy.reset(seed)

    def __call__(self, obs, env):
        frame = dataclasses.replace(env.last_frame, objects=[], seg=np.full_like(env.last_frame.seg, -1))
        scene = env.scene

        def forbidden(*args, **kwargs):
            raise AssertionError("a non-privileged baseline read the scene's ground truth")

        real = scene.top_down
        scene.top_down = forbidden
        try:
            return self.policy(obs, types.SimpleNamespace(last_frame=frame))
        finally:
            scene.top_down = real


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


def test_every_baseline_is_registered_with_documented_params():
    names = Registry().names("baseline")
    for name in ("random", "frontier", "nbv", "nbv-objects", "privileged-tour"):
        assert name in names
    for cls in (RandomPolicy, FrontierPolicy, NbvPolicy, NbvObjectsPolicy, PrivilegedTourPolicy):
        assert cls.Params.model_config.get("extra") == "forbid"
        for field_name, f in cls.Params.model_fields.items():
            assert f.description, f"{cls.__name__}.Params.{field_name} has no description"
            assert not f.is_required(), f"{cls.__name__}.Params.{field_name} has no default"
    assert PrivilegedTourPolicy.privileged and not NbvPolicy.privileged and not FrontierPolicy.privileged
    assert make_baseline("nbv-objects").name == "nbv-objects" and make_baseline("nbv").name == "nbv"


@pytest.mark.parametrize("name", ["frontier", "nbv", "nbv-objects", "privileged-tour"])
def test_baselines_honour_the_protocol_and_repeat_their_actions(env, name):
    acts = check_baseline(make_baseline(name, ctx=ctx_of(env)), env.scene, "boxes-03", steps=15)
    assert Action.QUERY not in acts


@pytest.mark.parametrize("name, params, word", [
    ("nbv", {"horizon": 0}, "horizon"),
    ("nbv", {"hrizon": 5}, "hrizon"),
    ("frontier", {"turn_cost": -1}, "turn_cost"),
    ("frontier", {"start_turn": "half"}, "start_turn"),
    ("privileged-tour", {"replan_every": "often"}, "replan_every"),
    ("nbv-objects", {"objects": -2}, "objects"),
])
def test_bad_params_raise_a_clear_error(name, params, word):
    with pytest.raises((SpecError, SemxError), match=word):
        make_baseline(name, params)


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
    cov = {}
    for name in ("random", "frontier"):
        policy = make_baseline(name, ctx=baseline_context(env.camera))
        recs = run(env, policy, ["boxes-01", "boxes-03"], 2)
        assert all(r.steps == 60 for r in recs)
        cov[name] = float(np.mean([r.coverage for r in recs]))
    assert cov["frontier"] > cov["random"] + 0.05, cov


def test_legacy_frontier_plays_the_old_explorers_actions(env):
    policy = Recorder(make_baseline("frontier", {"legacy": True}, ctx_of(env)))
    run(env, policy, ["boxes-02"], 1, seed=11)
    assert "".join(map(str, policy.actions)) == LEGACY_BOXES_02
    assert policy.actions[:12] == [int(Action.ROTATE_LEFT)] * 12  # the old full start turn


def test_frontier_start_turn_full_auto_and_none(env):
    def first_actions(params, n=12):
        obs, _ = env.reset(seed=1, options={"scene_id": "boxes-04"})
        p = FrontierPolicy(FrontierParams(**params), ctx=baseline_context(env.camera))
        acts = []
        for _ in range(n):
            a = p(obs, env)
            acts.append(a)
            obs, *_ = env.step(np.eye(4, dtype=np.float32)[int(a)])
        return acts, p

    assert first_actions({"legacy": True})[0] == [Action.ROTATE_LEFT] * 12  # 12 × 30° = one full turn
    assert first_actions({"start_turn": "full"})[0] == [Action.ROTATE_LEFT] * 12
    auto, p = first_actions({})
    # a 90°-high, 4:3 view spans 106°: nine turns show the whole circle, the rest is seen already
    assert p.started and 0 < p.spun <= 9 and len(set(auto[:p.spun])) == 1, auto
    assert Action.MOVE_FORWARD in auto
    none, p = first_actions({"start_turn": "none"})
    assert p.spun == 0 and none != auto


def test_repaired_frontier_is_never_stuck_and_moves_more(env):
    new = run(env, make_baseline("frontier", ctx=ctx_of(env)), BOXES, 2)
    old = run(env, make_baseline("frontier", {"legacy": True}, ctx_of(env)), BOXES, 2)
    assert all(r.stuck_steps < 20 for r in new), [r.stuck_steps for r in new]
    share = lambda recs: sum(r.actions[1] for r in recs) / sum(r.steps for r in recs)  # noqa: E731
    assert share(new) > share(old)
    assert np.mean([r.coverage for r in new]) >= np.mean([r.coverage for r in old]) - 0.02


def test_a_wedged_agent_tries_every_heading_until_one_moves():
    from semx.baselines.planning import FORWARD, LEFT, Prober, ViewModel

    view = ViewModel(half_fov=0.9, blind_m=1.5, radius_m=3.0, rotation=np.radians(30), step_m=0.25)
    prober = Prober(view)
    prober.start(1.0, 1.0, 0.2)
    yaw, acts = 0.2, []
    while (a := prober.next(1.0, 1.0, yaw)) is not None:  # every try is blocked
        acts.append(a)
        yaw += view.rotation if a == LEFT else 0.0
    assert acts.count(FORWARD) == 12 and acts.count(LEFT) == 11 and not prober.active
    prober.start(1.0, 1.0, 0.2)
    assert prober.next(1.0, 1.0, 0.2) == FORWARD
    assert prober.next(1.25, 1.0, 0.2) is None and not prober.active  # that try moved


def test_nbv_reads_only_its_frame_and_covers_at_least_as_much_as_the_old_frontier(env):
    nbv = run(env, Blindfolded(make_baseline("nbv", ctx=ctx_of(env))), BOXES, 1)
    old = run(env, make_baseline("frontier", {"legacy": True}, ctx_of(env)), BOXES, 1)
    assert all(r.steps == 60 for r in nbv)
    assert np.mean([r.coverage for r in nbv]) >= np.mean([r.coverage for r in old]), (
        [r.coverage for r in nbv], [r.coverage for r in old])
    assert all(r.stuck_steps < 20 for r in nbv)


def test_nbv_plans_a_100_step_episode_in_a_few_seconds(env):
    import time

    policy = make_baseline("nbv", ctx=ctx_of(env, 100))

    class Timed:
        name, spent = "nbv", 0.0

        def reset(self, seed):
            policy.reset(seed)

        def __call__(self, obs, e):
            t0 = time.perf_counter()
            try:
                return policy(obs, e)
            finally:
                Timed.spent += time.perf_counter() - t0

    before = env.max_steps
    env.max_steps = 100
    try:
        recs = run(env, Timed(), ["boxes-01"], 1, steps=100)
    finally:
        env.max_steps = before
    assert recs[0].steps == 100
    assert Timed.spent < 5.0, Timed.spent  # mapping included; about 1 s on an idle core


def test_nbv_objects_uses_its_detector_and_never_the_map(env):
    policy = make_baseline("nbv-objects", ctx=ctx_of(env))
    scene = env.scene

    class NoMap:
        name = "nbv-objects"

        def reset(self, seed):
            policy.reset(seed)

        def __call__(self, obs, e):
            real = scene.top_down
            scene.top_down = lambda *a, **k: (_ for _ in ()).throw(AssertionError("ground truth read"))
            try:
                return policy(obs, e)
            finally:
                scene.top_down = real

    recs = run(env, NoMap(), ["boxes-01"], 1)
    assert policy.detector is not None  # the spec's detector, built from the env's registry
    assert policy.sites and all(0.0 < site[3] <= 1.0 for site in policy.sites)  # detections on its map
    assert recs[0].stuck_steps < 20


def test_privileged_tour_beats_random(env):
    tour = run(env, make_baseline("privileged-tour", ctx=ctx_of(env)), ["boxes-01", "boxes-03"], 1)
    rnd = run(env, make_baseline("random", ctx=ctx_of(env)), ["boxes-01", "boxes-03"], 1)
    assert np.mean([r.coverage for r in tour]) > np.mean([r.coverage for r in rnd]) + 0.05
    # the tour's records say it read the ground truth, and every table labels its row so
    assert all(r.privileged for r in tour) and not any(r.privileged for r in rnd)
    tour = [dataclasses.replace(r, label="privileged-tour") for r in tour]
    rnd = [dataclasses.replace(r, label="random") for r in rnd]
    t1 = table1(rnd + tour)
    assert [row["label"] for row in t1.rows] == ["random", "privileged-tour (privileged)"]
    assert "'(privileged)'" in t1.note
    assert any(c.title.startswith("privileged-tour (privileged)") for c in table2(rnd + tour).columns)
    agent = [dataclasses.replace(r, label="Phase 1", phase=1, training_seed=0) for r in rnd]
    assert [c.baseline for c in comparisons(agent + rnd + tour)] == ["random", "privileged-tour (privileged)"]


def test_unique_cells_returns_what_numpys_row_unique_returns():
    from semx.baselines.lattice import unique_cells

    rng = np.random.default_rng(3)
    for n in (1, 2, 57, 4000):
        rc = rng.integers(-4, 90, size=(n, 2)).astype(np.int64)
        u, inv = unique_cells(rc)
        ref_u, ref_inv = np.unique(rc, axis=0, return_inverse=True)
        assert np.array_equal(u, ref_u) and np.array_equal(inv, ref_inv.reshape(-1))
        assert np.array_equal(u[inv], rc)
    empty_u, empty_inv = unique_cells(np.zeros((0, 2), np.int64))
    assert empty_u.shape == (0, 2) and empty_inv.shape == (0,)
