"""When to ask, on the real test-boxes scene with the scene-oracle backend: the agent's schedule
re-scored along its own path gives the levels its record holds, hindsight is at least as good
as any same-size timing, and a paid backend is refused."""

from __future__ import annotations

import pytest

from semx.baselines import baseline_context, make_baseline
from semx.env import make_env
from semx.errors import SemxError
from semx.evaluation.evaluator import EvalPlan, record_context, run_episode
from semx.evaluation.queries import new_cell_steps, when_to_ask
from semx.spec import spec_from_mapping
from tests.helpers.specs import boxes_scene, tiny_env

SPEC = {
    "scene": boxes_scene(scenes="all"),
    "env": tiny_env(max_steps=40),
    "reward": {"layers": [{"name": "geometric"}, {"name": "objects"}, {"name": "semantic"}]},
    "curriculum": [{"name": "all", "weights": {"geometric": 1.0, "objects": 1.0, "semantic": 1.0}, "steps": 100}],
}


@pytest.fixture(scope="module")
def setup():
    spec = spec_from_mapping(SPEC)
    env = make_env(spec)
    env.set_phase(dict(spec.curriculum[-1].weights), max_steps=40)
    yield spec, env
    env.close()


def test_schedules_on_a_random_path(setup):
    spec, env = setup
    plan = EvalPlan(["boxes-01", "boxes-02"], 2, 40, 3, 3.0)
    policy = make_baseline("random", ctx=baseline_context(env.camera))
    timings = when_to_ask(spec, env, policy, "random", plan, draws=5)
    assert len(timings) == 4
    # the same episodes again, as the evaluator runs them: the agent schedule's levels are its record's
    for t in timings:
        rec, _ = run_episode(env, policy, plan, t.scene_id, t.episode, "random", **record_context(spec))
        assert rec.query_levels == t.agent_levels
        assert t.counts["agent"] == rec.vlm_queries == t.counts["random"] == t.counts["hindsight"]
        assert t.counts["agent"] > 0  # a uniform policy asks about a quarter of the time
        assert t.mean_level["hindsight"] >= t.mean_level["agent"] - 1e-9
        assert t.mean_level["hindsight"] >= t.mean_level["random"] - 1e-9
        # scene-oracle's scores only fall as it remembers more: no schedule beats the bound
        assert t.mean_level["bound"] >= max(t.mean_level[s] for s in ("agent", "random", "hindsight")) - 1e-9
        assert 1 <= t.counts["new-cell"] <= t.steps
        assert all(-1.0 <= v <= 1.0 for v in t.mean_level.values() if v is not None)


def test_new_cell_steps_counts_first_entries_only():
    from types import SimpleNamespace as NS

    frames = [NS(pose=NS(x=x, y=0.1)) for x in (0.1, 0.2, 0.6, 0.7, 0.2, 1.1)]
    assert new_cell_steps(frames, 0.5) == [0, 2, 5]


def test_a_paid_backend_is_refused(setup):
    spec, env = setup
    other = spec.model_copy(update={"vlm": spec.vlm.model_copy(update={"plugin": "openai"})})
    with pytest.raises(SemxError, match="scene-oracle only"):
        when_to_ask(other, env, make_baseline("random"), "random", EvalPlan(["boxes-01"], 1, 5, 0, 3.0))


def test_the_summary_says_what_its_interval_is_over():
    from semx.evaluation.queries import summarize_timings

    def row(seed, agent, other):
        return {"training_seed": seed, "mean_level": {"agent": agent, "random": other, "new-cell": other,
                                                       "hindsight": agent + 0.5, "bound": 1.0}}

    one = [row(0, 0.5, 0.0), row(0, 0.3, 0.1), row(0, 0.4, 0.2)]
    over, lines = summarize_timings(one)
    assert over == "the episodes of one training seed"
    assert dict((n, d) for n, _, d in lines)["random"].startswith("+0.300 ±")
    many = one + [row(1, 0.2, 0.2), row(1, 0.0, 0.1)]
    over, lines = summarize_timings(many)
    assert over == "2 training seeds"
    # per-seed means of agent − random: 0.3 and −0.05, so +0.125 over the two seeds
    assert dict((n, d) for n, _, d in lines)["random"].startswith("+0.125 ±")
