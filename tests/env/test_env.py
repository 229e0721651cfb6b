"""ExploreEnv on the real test-boxes scene in pybullet: API checkers, determinism, collisions."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import semx.env  # noqa: F401  (registers semx/Explore-v0)
from semx.composition import run_detects_always
from semx.env import ENV_ID, ExploreEnv, depth_state, make_env
from semx.errors import SceneNotFoundError, SemxError
from semx.protocols import Action, Pose
from semx.spec import spec_from_mapping
from tests.helpers.specs import tiny_env


def one_hot(a: int) -> np.ndarray:
    v = np.full(4, -1.0, dtype=np.float32)
    v[a] = 1.0
    return v


def test_gymnasium_check_env(tiny_spec_dict):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(ENV_ID, spec=tiny_spec_dict)
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


def test_stable_baselines3_check_env(tiny_spec):
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(ENV_ID, spec=tiny_spec)
    check_env(env.unwrapped, warn=True)
    env.close()


def test_discrete_action_space_passes_checkers(tiny_spec_dict):
    from gymnasium.utils.env_checker import check_env

    tiny_spec_dict["env"]["action_space"] = "discrete"
    env = ExploreEnv(tiny_spec_dict)
    assert env.action_space == gym.spaces.Discrete(4)
    check_env(env)
    env.close()


def _rollout(env: ExploreEnv, seed: int, n: int = 15):
    rng = np.random.default_rng(123)
    obs, info = env.reset(seed=seed)
    out = [(obs.copy(), 0.0, info["pose"])]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(one_hot(int(rng.integers(4))))
        out.append((obs.copy(), r, info["pose"]))
        if term or trunc:
            break
    return out


def test_same_seed_same_episode_different_seed_different_start(tiny_spec):
    a, b = ExploreEnv(tiny_spec), ExploreEnv(tiny_spec)
    ra, rb = _rollout(a, 5), _rollout(b, 5)
    assert len(ra) == len(rb)
    for (oa, ra_, pa), (ob, rb_, pb) in zip(ra, rb):
        np.testing.assert_array_equal(oa, ob)
        assert ra_ == rb_ and pa == pb
    rc = _rollout(a, 6)
    assert rc[0][2] != ra[0][2]
    a.close()
    b.close()


def test_observation_is_the_depth_state_vector(tiny_spec):
    env = ExploreEnv(tiny_spec)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (16,) and obs.dtype == np.float32
    np.testing.assert_array_equal(obs, depth_state(env.last_frame.depth, 16, env.depth_max_m))
    assert 0.0 < obs.min() and obs.max() <= 1.0
    env.close()


def test_the_obstacles_reduction_is_the_observation_when_asked(tiny_spec):
    from semx.env import obstacle_state

    env = ExploreEnv(tiny_spec.model_copy(update={"env": tiny_spec.env.model_copy(update={"state_reduction": "obstacles"})}))
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs, obstacle_state(env.last_frame.depth, 16, env.depth_max_m, env.camera))
    obs, *_ = env.step(np.array([0, 1, 0, 0], dtype=np.float32))
    np.testing.assert_array_equal(obs, obstacle_state(env.last_frame.depth, 16, env.depth_max_m, env.camera))
    env.close()


def test_depth_state_takes_column_bin_minima_of_the_central_band():
    depth = np.full((8, 8), 4.0, dtype=np.float32)
    depth[0, :] = 0.1  # outside the band: ignored
    depth[3, 5] = 1.0  # inside the band, column bin 2 of 4
    vec = depth_state(depth, 4, depth_max=8.0)
    np.testing.assert_allclose(vec, [0.5, 0.5, 0.125, 0.5])


def test_walking_into_a_wall_collides_and_keeps_the_pose(tiny_spec):
    env = ExploreEnv(tiny_spec)
    env.reset(seed=0)
    env.scene.load("boxes-01")
    # stand in the free centre looking along +y, then walk until blocked
    scene = env.scene
    start = Pose(2.0, 2.0, math.pi / 2)
    scene.set_pose(start)
    poses, collided, rewards = [], [], []
    for _ in range(12):
        _, r, term, trunc, info = env.step(one_hot(Action.MOVE_FORWARD))
        poses.append(info["pose"])
        collided.append(info["collided"])
        rewards.append(r)
    first = collided.index(True)
    assert first >= 1  # it moved before it hit something
    assert poses[first] == poses[first - 1]
    assert all(p == poses[first] for p in poses[first:])  # pressing on stays put
    assert math.hypot(poses[first][0] - 2.0, poses[first][1] - 2.0) > 0.2
    assert rewards[first] == tiny_spec.reward.collision_penalty
    env.close()


def test_query_neither_moves_nor_renders(tiny_spec):
    env = ExploreEnv(tiny_spec)
    env.reset(seed=3)
    before = env.last_frame
    calls = []
    original = env.scene.world.render_raw
    env.scene.world.render_raw = lambda *a, **k: calls.append(1) or original(*a, **k)
    obs, r, term, trunc, info = env.step(one_hot(Action.QUERY))
    assert calls == []
    assert info["action"] == 3 and info["action_name"] == "VLM-Query"
    assert info["collided"] is False and info["vlm_queried"] is False
    assert info["pose"] == (before.pose.x, before.pose.y, before.pose.yaw)
    assert env.last_frame.rgb is before.rgb
    env.step(one_hot(Action.ROTATE_LEFT))
    assert calls == [1]
    env.close()


def test_truncates_at_max_steps_and_set_phase_changes_it(tiny_spec):
    env = ExploreEnv(tiny_spec)
    env.reset(seed=0)
    env.set_phase({}, scenes="boxes-03", max_steps=3)
    _, info = env.reset(seed=0)
    assert info["scene_id"] == "boxes-03"
    flags = [env.step(one_hot(0))[3] for _ in range(3)]
    assert flags == [False, False, True]
    with pytest.raises(SemxError, match="weights"):
        env.set_phase({"nope": 1.0})
    env.close()


def test_reset_chooses_scene_by_option_and_rejects_unknown_ids(tiny_spec):
    env = ExploreEnv(tiny_spec)
    _, info = env.reset(seed=0, options={"scene_id": "boxes-04"})
    assert info["scene_id"] == "boxes-04" and env.scene.scene_id == "boxes-04"
    with pytest.raises(SceneNotFoundError, match="did you mean 'boxes-04'"):
        env.reset(seed=0, options={"scene_id": "boxes-4"})
    env.close()


def test_bad_action_is_a_one_line_error(tiny_spec):
    env = ExploreEnv(tiny_spec)
    env.reset(seed=0)
    with pytest.raises(SemxError, match="^action: expected 4 finite values"):
        env.step(np.zeros(3, dtype=np.float32))
    env.close()


def test_render_returns_the_rgb_frame(tiny_spec):
    env = ExploreEnv(tiny_spec)
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8 and img.std() > 5
    assert env.renderer == "tiny"
    env.close()


# built from the env part alone ----------------------------------------------------------------

TINY_ENV = tiny_env(max_steps=7, renderer="tiny")


def test_env_settings_or_their_mapping_build_with_the_full_run_spec_defaults():
    from semx.spec import EnvSettings, RunSpec

    defaults = RunSpec()
    for given in (EnvSettings(**TINY_ENV), dict(TINY_ENV)):
        env = ExploreEnv.from_settings(given)
        s = env.run_spec
        assert s.env == EnvSettings(**TINY_ENV)
        assert (s.scene, s.reward, s.detector, s.vlm, s.curriculum) == (
            defaults.scene, defaults.reward, defaults.detector, defaults.vlm, defaults.curriculum)
        assert env.observation_space.shape == (16,) and env.max_steps == 7
        obs, info = env.reset(seed=0)
        assert obs.shape == (16,) and info["scene_id"] in env.scene.resolve("train")
        env.close()
    # the same as a RunSpec with only that env part
    assert ExploreEnv.from_settings(dict(TINY_ENV)).run_spec == RunSpec(env=EnvSettings(**TINY_ENV))


def test_a_mapping_is_a_run_spec_mapping_and_env_fields_at_its_top_are_refused():
    from semx.errors import SemxError, SpecError
    from semx.spec import EnvSettings

    with pytest.raises(SpecError) as info:
        ExploreEnv({"seed": 1, "width": 64})
    assert any(p.path == "width" for p in info.value.problems)
    with pytest.raises(SpecError):
        ExploreEnv({"width": 64, "heigth": 48})  # a typo is not silently ignored
    with pytest.raises(SpecError) as info:
        ExploreEnv(dict(TINY_ENV))  # the env part alone goes through from_settings, not guessed from its keys
    assert {p.path for p in info.value.problems} == set(TINY_ENV)
    with pytest.raises(SemxError, match="from_settings"):
        ExploreEnv(EnvSettings(**TINY_ENV))


def test_gymnasium_make_takes_an_env_spec_env_kwarg_and_env_fields(tiny_spec):
    from semx.spec import EnvSettings

    for kwargs in ({"spec": EnvSettings(**TINY_ENV)}, {"env": EnvSettings(**TINY_ENV)}, {"env": dict(TINY_ENV)}, TINY_ENV):
        env = gym.make(ENV_ID, **kwargs)
        assert env.unwrapped.run_spec.env == EnvSettings(**TINY_ENV), kwargs
        env.close()
    # env fields update the env part of a given spec and keep the rest of it
    env = gym.make(ENV_ID, spec=tiny_spec, max_steps=5, state_size=8)
    run = env.unwrapped.run_spec
    assert run.env.max_steps == 5 and run.env.state_size == 8 and run.env.width == tiny_spec.env.width
    assert run.scene == tiny_spec.scene and run.seed == tiny_spec.seed
    env.close()
    with pytest.raises(SemxError, match="unknown keyword 'widht'.*did you mean 'width'"):
        gym.make(ENV_ID, widht=64)


def test_observe_last_action_appends_the_action_and_the_collision(tiny_spec_dict):
    from gymnasium.utils.env_checker import check_env

    tiny_spec_dict["env"]["observe_last_action"] = True
    assert ExploreEnv(tiny_spec_dict).observation_space.shape == (16,)  # the bare env: the paper's state
    env = make_env(tiny_spec_dict)  # under the wrapper the spec turns on
    n = env.state_size
    assert env.observation_space.shape == (n + 5,)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs[n:].tolist() == [0.0] * 5  # nothing done yet
    env.scene.load("boxes-01")
    env.scene.set_pose(Pose(2.0, 2.0, math.pi / 2))
    obs, _, _, _, _ = env.step(one_hot(Action.QUERY))
    assert obs[n:].tolist() == [0.0, 0.0, 0.0, 1.0, 0.0]
    for _ in range(12):  # walk into the wall ahead
        obs, _, _, _, info = env.step(one_hot(Action.MOVE_FORWARD))
        if info["collided"]:
            break
    assert info["collided"] and obs[n:].tolist() == [0.0, 1.0, 0.0, 0.0, 1.0]
    # the depth part is the same vector as without the extras
    assert np.array_equal(obs[:n], depth_state(env.last_frame.depth, n, env.depth_max_m))
    env.close()


def _objects_curriculum(tiny_spec_dict, relabel):
    tiny_spec_dict["reward"] = {"layers": [{"name": "geometric", "params": {"detector": "fast"}}, {"name": "objects"}]}
    tiny_spec_dict["curriculum"] = [
        {"name": "geometric", "weights": {"geometric": 1.0}, "steps": 10},
        {"name": "object-aware", "weights": {"geometric": 0.25, "objects": 0.75}, "steps": 10},
    ]
    tiny_spec_dict["agent"] = {"relabel": relabel}
    spec = spec_from_mapping(tiny_spec_dict)
    return make_env(spec, detect_always=run_detects_always(spec))  # a run's env, as its trainer builds it


def test_relabelled_runs_score_detection_layers_in_every_phase(tiny_spec_dict):
    """Phase 1 weighs `objects` 0, but its raw term is stored and re-weighted in phase 2: it must
    come from real detections, not be 0 because no detector ran."""
    env = _objects_curriculum(tiny_spec_dict, "relabel")
    env.reset(seed=3)
    infos = [env.step(one_hot(Action.ROTATE_LEFT))[4] for _ in range(12)]
    assert all(info["detector_ran"] for info in infos)
    assert sum(info["reward_terms"]["objects"] for info in infos) > 0  # a full turn sees new classes
    assert all(not info["detector_called"] for info in infos)  # not a TDC call: the agent asked nothing
    env.close()
    # a run that keeps or clears its buffer at a phase change never re-weights: no detector in phase 1
    env = _objects_curriculum(tiny_spec_dict, "keep")
    env.reset(seed=3)
    info = env.step(one_hot(Action.ROTATE_LEFT))[4]
    assert not info["detector_ran"] and info["reward_terms"]["objects"] == 0.0
    env.close()


def test_obstacle_state_leaves_floor_and_ceiling_out():
    """A synthetic frame: floor below the horizon, a ceiling above, and a low table 1.5 m away in
    columns 10–19 (only its bottom rows show it). The band reads the floor past the table; the
    obstacles reading reads the table there and the free depth elsewhere."""
    from semx.env import obstacle_state
    from semx.protocols import CameraIntrinsics

    cam = CameraIntrinsics(width=64, height=96, fov_deg=90.0, height_m=1.5)
    rows = np.arange(96, dtype=np.float32)[:, None]
    below = (rows + 1 - 48) / cam.fy  # tan of each row's ray below the horizon, as TinyRenderer samples it
    depth = np.where(below > 0, 1.5 / np.maximum(below, 1e-6), 1.0 / np.maximum(-below, 1e-6))  # floor, ceiling 2.5 m
    depth = np.minimum(depth, 9.0).astype(np.float32) * np.ones((1, 64), np.float32)
    table_rows = 1.5 - 1.5 * below[:, 0] <= 0.6  # rows whose ray meets the table's 0.6 m height inside 1.5 m
    assert table_rows[: (3 * 96) // 4].sum() == 0  # all of them below the band
    depth[np.ix_(table_rows, np.arange(10, 20))] = 1.5
    band = depth_state(depth, 8, 5.0) * 5.0
    seen = obstacle_state(depth, 8, 5.0, cam) * 5.0
    # the band cannot tell the table's bins (1 and 2: columns 8–23) from free ones: it reads the
    # ceiling's nearest row in all of them
    assert band[1] == pytest.approx(band[0]) and band[2] == pytest.approx(band[0]) and band[0] > 1.9
    assert seen[1] == pytest.approx(1.5) and seen[2] == pytest.approx(1.5)
    assert seen[0] == pytest.approx(5.0) and seen[7] == pytest.approx(5.0)  # nothing to hit: depth_max
