"""The observation extras as gymnasium wrappers, the composition plan, and build errors naming the field."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from semx.composition import plan_composition, plugin_context, run_detects_always
from semx.env import (ENV_ID, EgoMapObservation, ExploreEnv, LastActionObservation, make_env, observe, spec_wrappers,
                      unwrap_env)
from semx.errors import PluginError, SemxError
from semx.perception.egomap import EGOMAP_SIZE
from semx.perception.oracle import OracleSegDetector
from semx.registry import Registry
from semx.spec import spec_from_mapping


def _rollout(env, seed=3, n=14):
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(n):
        a = np.full(4, -1.0, dtype=np.float32)
        a[int(rng.integers(4))] = 1.0
        obs, _, terminated, truncated, _ = env.step(a)
        out.append(obs)
        if terminated or truncated:
            break
    return np.stack(out)


@pytest.fixture
def extras_spec(tiny_spec_dict):
    tiny_spec_dict["env"].update(observe_last_action=True, observe_map=True)
    return tiny_spec_dict


def test_the_bare_env_observes_the_depth_state_and_the_wrappers_append_in_order(extras_spec):
    bare = ExploreEnv(extras_spec)
    n = bare.state_size
    assert bare.observation_space.shape == (n,)
    env = EgoMapObservation(LastActionObservation(bare))
    assert env.observation_space.shape == (n + 5 + EGOMAP_SIZE,)
    assert unwrap_env(env) is bare
    obs = _rollout(env)
    assert obs.dtype == np.float32 and np.all((obs >= 0) & (obs <= 1))
    assert obs[0, n:n + 5].tolist() == [0.0] * 5  # nothing done yet after a reset
    assert np.all(obs[1:, n:n + 4].sum(axis=1) == 1.0)  # one action one-hot per step
    env.close()


def test_the_factories_apply_the_wrappers_the_spec_turns_on(extras_spec):
    from semx.envpool import default_env

    assert spec_wrappers(spec_from_mapping(extras_spec)) == ["last_action", "map"]
    by_hand = _rollout(observe(ExploreEnv(extras_spec), ["last_action", "map"]))
    for env in (make_env(extras_spec), gym.make(ENV_ID, spec=extras_spec), default_env(extras_spec, None, 0, 1)):
        assert np.array_equal(_rollout(env), by_hand)  # the same observations, value for value
        env.close()


def test_gymnasium_make_names_the_wrappers(tiny_spec_dict):
    env = gym.make(ENV_ID, spec=tiny_spec_dict, wrappers=["map"])
    assert env.observation_space.shape == (16 + EGOMAP_SIZE,)
    env.close()
    tiny_spec_dict["env"]["observe_map"] = True
    env = gym.make(ENV_ID, spec=tiny_spec_dict, wrappers=[])  # none, whatever the spec says
    assert env.observation_space.shape == (16,)
    env.close()
    with pytest.raises(SemxError, match="did you mean 'last_action'"):
        observe(ExploreEnv(tiny_spec_dict), ["last-action"])


def test_a_wrapped_env_answers_the_env_attributes_it_does_not_change(extras_spec):
    env = make_env(extras_spec)
    env.reset(seed=0)
    assert env.last_frame is unwrap_env(env).last_frame and env.scene is unwrap_env(env).scene
    assert env.reward_names == unwrap_env(env).reward_names
    with pytest.raises(AttributeError):
        env.no_such_attribute  # noqa: B018
    env.close()


def test_the_sb3_vector_env_observes_what_the_trainer_does(extras_spec):
    pytest.importorskip("stable_baselines3")
    from gymnasium.vector import AutoresetMode

    from semx.envpool import to_sb3

    venv = to_sb3(gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", spec=extras_spec,
                               vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP}))
    assert venv.observation_space.shape == (16 + 5 + EGOMAP_SIZE,)
    assert venv.reset().shape == (2, 16 + 5 + EGOMAP_SIZE)
    venv.close()


# the composition plan ---------------------------------------------------------------------------


def _curriculum_spec(tiny_spec_dict, **env):
    tiny_spec_dict["env"].update(env)
    tiny_spec_dict["reward"] = {"layers": [{"name": "geometric"}, {"name": "objects"}, {"name": "semantic"}]}
    tiny_spec_dict["curriculum"] = [
        {"name": "a", "weights": {"geometric": 1.0}, "steps": 5},
        {"name": "b", "weights": {"geometric": 0.5, "objects": 0.5}, "steps": 5},
    ]
    return spec_from_mapping(tiny_spec_dict)


REQUIRES = {"geometric": frozenset(), "objects": frozenset({"detections"}), "semantic": frozenset({"vlm"})}


def test_the_plan_says_what_each_phase_needs(tiny_spec_dict):
    spec = _curriculum_spec(tiny_spec_dict, query_target="vlm")
    plan = plan_composition(spec, REQUIRES)
    assert [(p.detector, p.vlm) for p in plan.phases] == [(False, False), (True, False)]
    assert plan.idle == {"semantic"} and plan.detector and not plan.vlm
    assert not plan.detections_always and not plan.segmentation(plan.phases[0].requires)
    assert plan.needs_under({"semantic": 1.0}).vlm  # a weighting the curriculum does not list
    always = plan_composition(spec, REQUIRES, detect_always=True)
    assert always.detections_always and always.segmentation(always.phases[0].requires)
    assert run_detects_always(spec)  # the default agent.relabel: relabel
    detector_queries = plan_composition(_curriculum_spec(tiny_spec_dict, query_target="detector"), REQUIRES)
    assert all(p.detector for p in detector_queries.phases)


def test_the_env_follows_its_plan_and_detects_always_only_when_asked(tiny_spec_dict):
    spec = _curriculum_spec(tiny_spec_dict)
    plain, always = ExploreEnv(spec), ExploreEnv(spec, detect_always=True)
    assert plain.composition == plan_composition(spec, REQUIRES)
    assert not plain.segmentation_needed and always.segmentation_needed
    for env in (plain, always):
        env.reset(seed=3)
    a = np.array([1.0, -1.0, -1.0, -1.0], dtype=np.float32)
    assert not plain.step(a)[4]["detector_ran"] and always.step(a)[4]["detector_ran"]
    plain.close()
    always.close()


def test_plugin_contexts_are_seeded_per_kind_and_env():
    spec = spec_from_mapping({"seed": 5})
    scene = plugin_context(spec, "scene", env_index=1, run_dir="/r")
    assert scene.run_dir == "/r" and scene.extras["step_size_m"] == spec.env.step_size_m
    assert plugin_context(spec, "detector").seed != plugin_context(spec, "detector", env_index=1).seed
    assert plugin_context(spec, "vlm_backend", env_index=1, env_count=3).extras == {"budget_share": (1, 3)}
    assert plugin_context(spec, "detector", purpose="check").seed == 5
    assert plugin_context(spec, "detector", purpose="eval").run_dir is None


# build errors ----------------------------------------------------------------------------------------


class _BrokenDetector(OracleSegDetector):
    def __init__(self, params, ctx):
        raise ZeroDivisionError("bug in the detector")


def test_a_plugin_that_fails_while_the_env_builds_it_names_the_spec_field(tiny_spec_dict, tmp_path):
    reg = Registry()
    reg.register("detector", "broken", _BrokenDetector)
    tiny_spec_dict["env"]["query_target"] = "detector"
    tiny_spec_dict["detector"] = {"plugin": "broken"}
    with pytest.raises(PluginError, match=r"^<spec>: detector\.plugin: plugin .*failed to start: ZeroDivisionError"):
        ExploreEnv(tiny_spec_dict, registry=reg)
    with pytest.raises(PluginError) as info:
        make_env(tiny_spec_dict, tmp_path, reg)
    assert str(info.value).startswith(f"{tmp_path / 'spec.yaml'}: detector.plugin: ")
    from semx.registry import spec_plugin_problems

    (problem,) = spec_plugin_problems(spec_from_mapping(tiny_spec_dict), reg, source="s.yaml", build=True)
    assert (problem.path, problem.message) == ("detector.plugin", str(info.value).split(": ", 2)[2])


def test_the_loop_values_count_standing_still_repeats_and_visits(tiny_spec_dict):
    """Turning on the spot: the steps since a move, the repeats and the cell's visits all grow,
    and keep growing past 5 (where the own map's visit count stops); a forward move that goes
    somewhere sets the first back to 0 and the repeats to 1."""
    from semx.env import LOOP_SIZE, LoopObservation

    tiny_spec_dict["env"].update(observe_loop=True)
    env = make_env(tiny_spec_dict)
    assert spec_wrappers(spec_from_mapping(tiny_spec_dict)) == ["loop"]
    assert isinstance(env, LoopObservation) and LOOP_SIZE == 3
    obs, _ = env.reset(seed=0)
    n = unwrap_env(env).state_size
    scale = np.log1p(unwrap_env(env).max_steps)
    assert obs[n:].tolist() == pytest.approx([0.0, 0.0, np.log1p(1) / scale])
    left = np.array([1, -1, -1, -1], dtype=np.float32)
    for k in range(1, 9):
        obs, *_ = env.step(left)
        assert obs[n:] == pytest.approx([np.log1p(k) / scale, np.log1p(k) / scale, np.log1p(k + 1) / scale], abs=1e-6)
    fwd = np.array([-1, 1, -1, -1], dtype=np.float32)
    for _ in range(12):  # turn until a forward move goes somewhere
        obs, _, _, _, info = env.step(fwd)
        if not info["collided"]:
            break
        obs, *_ = env.step(left)
    assert not info["collided"], "no free direction from the start"
    assert obs[n] == 0.0 and obs[n + 1] == pytest.approx(np.log1p(1) / scale)
    env.close()


@pytest.mark.parametrize("planner", ["frontier", "nbv"])
def test_a_policy_that_follows_the_advice_plays_the_planners_episode(tiny_spec_dict, planner):
    """``env.observe_advice``: following the appended one-hot step for step gives the actions the
    baseline plays when it drives the same episode itself; leaving it, the planner plans again."""
    from semx.baselines import baseline_context, make_baseline
    from semx.env import ADVICE_SIZE, AdviceObservation

    plain = spec_from_mapping(tiny_spec_dict)
    tiny_spec_dict["env"].update(observe_advice=planner)
    env = make_env(tiny_spec_dict)
    assert spec_wrappers(spec_from_mapping(tiny_spec_dict)) == [f"advice-{planner}"]
    assert isinstance(env, AdviceObservation) and ADVICE_SIZE == 3
    n = unwrap_env(env).state_size
    obs, _ = env.reset(seed=4)
    followed = []
    for _ in range(30):
        assert obs[n:].sum() == 1.0  # one action advised, never a query
        followed.append(int(np.argmax(obs[n:])))
        obs, *_ = env.step(np.where(np.arange(4) == followed[-1], 1.0, -1.0).astype(np.float32))
    env.close()

    bare = make_env(plain)
    base = unwrap_env(bare)
    ctx = baseline_context(base.camera, step_size_m=plain.env.step_size_m, rotation_deg=plain.env.rotation_deg,
                           visibility_m=plain.eval.visibility_m, max_steps=plain.env.max_steps)
    driver = make_baseline(planner, None, ctx)
    obs, _ = bare.reset(seed=4)
    driver.reset(4)
    played = []
    for _ in range(30):
        played.append(int(driver(obs, base)))
        obs, *_ = bare.step(np.where(np.arange(4) == played[-1], 1.0, -1.0).astype(np.float32))
    bare.close()
    assert followed == played and len(set(played)) > 1

    env = make_env(tiny_spec_dict)
    obs, _ = env.reset(seed=4)
    seen = []
    decide = env.planner.__call__

    class Spy(type(env.planner)):
        def __call__(self, o, e):
            seen.append((self.last_action, list(self.plan)))
            return decide(o, e)

    env.planner.__class__ = Spy
    query = np.array([-1, -1, -1, 1], dtype=np.float32)
    obs, *_ = env.step(query)  # not the advice: the planner is told, its plan dropped, then it advises
    assert seen == [(3, [])] and obs[n:].sum() == 1.0
    env.close()


def test_a_privileged_planner_cannot_advise(tiny_spec_dict, monkeypatch):
    from semx.env.wrappers import FrontierAdvice

    monkeypatch.setattr(FrontierAdvice, "planner_name", "privileged-tour")
    tiny_spec_dict["env"].update(observe_advice="frontier")
    with pytest.raises(SemxError, match="reads the scene's ground truth"):
        make_env(tiny_spec_dict)


def test_the_grid_is_the_agents_own_map_turned_with_it(tiny_spec_dict):
    """``env.observe_grid``: 512 values in [0, 1] after the others; a query leaves them as they
    were; a full turn on the spot brings the same heading back with at least the floor seen before
    (the map only grows), and the crop at another heading differs (it turns with the agent)."""
    from semx.env import GridObservation
    from semx.perception.egogrid import EGOGRID_SIZE

    tiny_spec_dict["env"].update(observe_grid=True, observe_advice="frontier")
    spec = spec_from_mapping(tiny_spec_dict)
    assert spec_wrappers(spec) == ["grid", "advice-frontier"]
    env = make_env(spec)
    grid_env = env.env
    assert isinstance(grid_env, GridObservation)
    n = unwrap_env(env).state_size
    assert env.observation_space.shape == (n + EGOGRID_SIZE + 3,)
    obs, _ = env.reset(seed=1)
    first = obs[n:n + EGOGRID_SIZE]
    assert 0.0 <= first.min() and first.max() <= 1.0 and first.sum() > 0
    query = np.array([-1, -1, -1, 1], dtype=np.float32)
    obs, *_ = env.step(query)
    assert np.array_equal(obs[n:n + EGOGRID_SIZE], first)
    turns = int(round(360 / spec.env.rotation_deg))
    left = np.array([1, -1, -1, -1], dtype=np.float32)
    crops = []
    for _ in range(turns):
        obs, *_ = env.step(left)
        crops.append(obs[n:n + EGOGRID_SIZE].reshape(2, 16, 16))
    back = crops[-1]
    seen0 = first.reshape(2, 16, 16)[0]
    assert (back[0] >= seen0 - 1e-6).all() and back[0].sum() > seen0.sum()
    assert not np.array_equal(crops[0], back)
    env.close()
