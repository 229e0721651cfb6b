"""agent.imitation (semx/training/imitation.py): DAgger from a planner on the agent's own map
before PPO's curriculum, the value-only warm-up after it, and what a run records and resumes."""

import numpy as np
import pytest
import torch
from gymnasium import spaces

from semx.agent.algos import make_agent
from semx.config.runspec import run_problems
from semx.errors import SemxError
from semx.spec import AgentSpec, spec_from_mapping
from semx.training.events import Callback
from semx.training.imitation import imitate, round_steps, teacher_share
from semx.training.trainer import Trainer
from tests.helpers.trainer import run_trainer

pytest.importorskip("stable_baselines3")
torch.set_num_threads(1)

IMITATION = {"teacher": "frontier", "steps": 60, "rounds": 3, "epochs": 20, "batch_size": 16, "lr": 3e-3}


def imitating_spec(tiny_spec_dict, **imitation):
    tiny_spec_dict["agent"] = {"algo": "ppo", "gamma": 0.9, "ppo": {"n_steps": 16, "batch_size": 8, "hidden": [16]},
                               "imitation": {**IMITATION, **imitation}}
    tiny_spec_dict["curriculum"] = [{"name": "only", "weights": {}, "steps": 40}]
    return spec_from_mapping(tiny_spec_dict)


class Rounds(Callback):
    """Keeps what the imitation hooks report."""

    def __init__(self):
        self.calls, self.rounds = [], []

    def on_imitation(self, trainer, done, total):
        self.calls.append((done, total))

    def on_imitation_end(self, trainer, rounds):
        self.rounds.append(rounds)


def test_rounds_split_the_steps_and_hand_the_driving_over_to_the_learner():
    assert round_steps(10, 3) == [4, 3, 3] and sum(round_steps(5000, 4)) == 5000
    assert [teacher_share(r, 4) for r in range(4)] == [1.0, 0.75, 0.5, 0.25]


def test_fit_labels_fits_the_action_distribution_and_leaves_the_value_and_ppos_optimiser():
    observation_space = spaces.Box(0.0, 1.0, (3,), dtype=np.float32)
    agent = make_agent(observation_space, spaces.Box(-1.0, 1.0, (4,), dtype=np.float32),
                       AgentSpec(algo="ppo", ppo={"hidden": [32]}))
    rng = np.random.default_rng(0)
    obs = rng.uniform(0, 1, (400, 3)).astype(np.float32)
    labels = np.argmax(obs, axis=1)  # the teacher: the index of the largest value (never action 3)
    value = [p.detach().clone() for p in agent.policy.value_net.parameters()]
    optimiser = {k: v for k, v in agent.policy.optimizer.state_dict().items()}
    before = agent.fit_labels(obs, labels, epochs=1, batch_size=400, lr=1e-5, rng=rng)
    after = agent.fit_labels(obs, labels, epochs=60, batch_size=64, lr=3e-3, rng=rng)
    assert before["accuracy"] < 0.6 < 0.9 < after["accuracy"] and after["loss"] < before["loss"]
    assert all(torch.equal(a, b) for a, b in zip(value, agent.policy.value_net.parameters()))
    assert agent.policy.optimizer.state_dict()["state"] == optimiser["state"] == {}  # PPO's Adam never stepped
    test = rng.uniform(0, 1, (200, 3)).astype(np.float32)
    assert (np.array([agent.act(o).argmax() for o in test]) == test.argmax(axis=1)).mean() > 0.9


def test_the_warm_up_rollout_trains_only_the_value_then_ppo_trains_both(tiny_spec_dict):
    observation_space = spaces.Box(0.0, 1.0, (3,), dtype=np.float32)
    agent = make_agent(observation_space, spaces.Box(-1.0, 1.0, (4,), dtype=np.float32),
                       AgentSpec(algo="ppo", ppo={"n_steps": 8, "batch_size": 8, "hidden": [8]},
                                 imitation={"critic_warmup": 1}))
    agent.warmup_rollouts = 1
    rng = np.random.default_rng(1)

    def rollout():
        actor = [p.detach().clone() for p in agent.actor_parameters()]
        critic = [p.detach().clone() for p in agent.policy.value_net.parameters()]
        for _ in range(8):
            obs = rng.uniform(0, 1, 3).astype(np.float32)
            agent.observe(obs, agent.act(obs, noise=np.zeros(4)), float(rng.uniform()), obs, True, True)
        return (any(not torch.equal(a, b) for a, b in zip(actor, agent.actor_parameters())),
                any(not torch.equal(a, b) for a, b in zip(critic, agent.policy.value_net.parameters())))

    assert rollout() == (False, True) and agent.warmup_rollouts == 0
    assert rollout() == (True, True)
    assert all(p.requires_grad for p in agent.actor_parameters())


def test_a_run_imitates_once_before_its_curriculum_and_a_resume_does_not_again(tiny_spec_dict):
    spec = imitating_spec(tiny_spec_dict)
    seen = Rounds()
    trainer = Trainer(spec, callbacks=[seen])
    try:
        trainer.run()
        state = trainer.state_dict()
        assert trainer.global_step == 40 and trainer.collector.episodes == 2  # the curriculum's own episodes
    finally:
        trainer.close()
    [rounds] = seen.rounds
    assert [r["steps"] for r in rounds] == [20, 20, 20] and [r["labels"] for r in rounds] == [20, 40, 60]
    assert rounds[0]["teacher_share"] == 1.0 and rounds[-1]["teacher_share"] < 1.0
    assert seen.calls[0] == (0, 60) and seen.calls[-1] == (60, 60)
    assert state["agent"]["imitation"] == {"done": True, "warmup": 0}  # 40 steps: 2 rollouts, warm-up spent

    again = Rounds()
    resumed = Trainer(spec, callbacks=[again])
    try:
        resumed.load_state_dict(state)
        resumed.phase_index, resumed.phase_step = 0, 0  # back at the start of the phase, imitated
        resumed.run()
    finally:
        resumed.close()
    assert again.rounds == [] and again.calls == []


def test_the_progress_shows_the_imitation_above_the_first_phase_it_runs_before(tiny_spec_dict):
    from semx.cli._display import ProgressDisplay

    display = ProgressDisplay()
    run_trainer(imitating_spec(tiny_spec_dict), display)
    tasks = display.progress.tasks
    assert [t.description for t in tasks] == ["Imitation of frontier", "Phase 1/1 only"]
    assert [(t.completed, t.total) for t in tasks] == [(60, 60), (40, 40)]
    assert "60 labels" in tasks[0].fields["stats"] and "ep 2" in tasks[1].fields["stats"]


def test_the_teacher_labels_are_the_planners_own_actions_on_its_episodes(tiny_spec_dict):
    """Round 1 (β = 1) drives with the teacher: its actions are what the planner plays when it
    drives the same episodes itself, so the labels are the planner's."""
    from semx.baselines import baseline_context, make_baseline
    from semx.env import make_env
    from semx.env.wrappers import tell_planner
    from semx.protocols import Action
    from semx.seeding import derive

    spec = imitating_spec(tiny_spec_dict, rounds=1, steps=25)
    labels = []

    class Keep:
        def __init__(self, agent):
            self.agent = agent

        def __getattr__(self, name):
            return getattr(self.agent, name)

        def fit_labels(self, obs, y, **kw):
            labels.extend(int(v) for v in y)
            return self.agent.fit_labels(obs, y, **kw)

    trainer = Trainer(spec)
    try:
        trainer.agent = Keep(trainer.agent)
        imitate(trainer)
    finally:
        trainer.close()
    env = make_env(spec)
    base = env.unwrapped
    ctx = baseline_context(base.camera, step_size_m=spec.env.step_size_m, rotation_deg=spec.env.rotation_deg,
                           visibility_m=spec.eval.visibility_m, max_steps=spec.env.max_steps)
    driver = make_baseline("frontier", None, ctx)
    played, episode, ended = [], 0, True
    while len(played) < 25:
        if ended:
            seed = derive(spec.seed, "imitation-episode", episode)
            env.reset(seed=seed)
            driver.reset(seed)
            episode += 1
        advice = Action(int(driver(None, base)))
        played.append(int(advice))
        _, _, terminated, truncated, info = env.step(np.where(np.arange(4) == int(advice), 1.0, -1.0).astype(np.float32))
        tell_planner(driver, advice, Action(int(info["action"])))
        ended = terminated or truncated
    env.close()
    assert episode == 2 and labels == played  # 25 steps of 20-step episodes
    assert len(set(played)) > 1


def test_imitation_needs_ppo_runs_in_process_and_refuses_a_privileged_teacher(tiny_spec_dict, monkeypatch):
    with pytest.raises(ValueError, match="imitation needs algo 'ppo' or 'maskable-ppo'"):
        AgentSpec(algo="ddpg", imitation={})
    with pytest.raises(ValueError, match="teacher"):
        AgentSpec(algo="ppo", imitation={"teacher": "privileged-tour"})
    spec = imitating_spec(tiny_spec_dict)
    assert run_problems(spec) == []
    workers = spec.model_copy(update={"train": spec.train.model_copy(update={"env_workers": 1})})
    [problem] = run_problems(workers)
    assert problem.path == "agent.imitation" and "env_workers 0" in problem.message

    from semx.training import imitation

    monkeypatch.setattr(imitation, "own_map_planner", _privileged)
    with pytest.raises(SemxError, match="agent.imitation.teacher: 'privileged-tour' reads the scene's ground truth"):
        run_trainer(spec)


def _privileged(env, name, field):
    from semx.env.wrappers import own_map_planner

    return own_map_planner(env, "privileged-tour", field)


def test_a_run_stopped_after_its_imitation_resumes_from_it_and_ends_as_the_uninterrupted_run(tmp_path, tiny_spec_dict):
    """The checkpoint written when the imitation ends (step 0) is a resume point: the run continued
    from it does not imitate again, and it ends on the same policy, value and counters as the run
    that never stopped."""
    import json
    import shutil

    import yaml

    from semx.training import checkpoints as ckpt
    from semx.training.run_training import train

    data = imitating_spec(tiny_spec_dict).model_dump(mode="json")
    data["train"].update(checkpoint_every=1000, keep_checkpoints=10, tensorboard=False)
    path = tmp_path / "imitate.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    whole = train(path, name="whole", output_dir=tmp_path, handle_signals=False)
    assert whole.result is not None and whole.result.completed
    checkpoints = whole.path / "checkpoints"
    first = ckpt.load(checkpoints / "step-000000000.pt")
    assert first["counters"]["global_step"] == 0 and first["agent"]["imitation"]["done"]

    # the same run as it stood had it been stopped before its first curriculum step checkpoint
    stopped = tmp_path / "stopped"
    shutil.copytree(whole.path, stopped)
    for kept in (stopped / "checkpoints").iterdir():
        if kept.name != "step-000000000.pt":
            kept.unlink()
    meta = json.loads((stopped / "metadata.json").read_text(encoding="utf-8"))
    (stopped / "metadata.json").write_text(json.dumps({**meta, "status": "interrupted"}), encoding="utf-8")
    warned: list[str] = []
    resumed = train(resume=stopped, handle_signals=False, warn=warned.append)
    assert resumed.result is not None and resumed.result.completed
    assert any("from step-000000000.pt" in w for w in warned), warned
    records = [json.loads(line) for line in (stopped / "metrics.jsonl").read_text(encoding="utf-8").splitlines()]
    assert [r["round"] for r in records if r["type"] == "imitation"] == [1, 2, 3]  # once, before the stop

    a, b = ckpt.load(checkpoints / "phase-1.pt"), ckpt.load(stopped / "checkpoints" / "phase-1.pt")
    assert a["counters"] == b["counters"]
    policy_a, policy_b = a["agent"]["policy"], b["agent"]["policy"]
    assert policy_a.keys() == policy_b.keys() and all(torch.equal(policy_a[k], policy_b[k]) for k in policy_a)


def test_a_stop_during_the_imitation_ends_the_run_at_once_and_its_resume_is_the_uninterrupted_run(tmp_path,
                                                                                                   tiny_spec_dict):
    """A stop request during the imitation (what the first Ctrl-C is) ends the run after the
    current step, not after the whole imitation; nothing half-imitated is checkpointed, and the
    resume imitates from its first step and ends on the uninterrupted run's policy and counters."""
    import json

    import yaml

    from semx.training import checkpoints as ckpt
    from semx.training.run_training import train

    class StopAt(Callback):
        def __init__(self, at):
            self.at, self.calls = at, []

        def on_imitation(self, trainer, done, total):
            self.calls.append(done)
            return done < self.at

    data = imitating_spec(tiny_spec_dict).model_dump(mode="json")
    data["train"].update(checkpoint_every=1000, keep_checkpoints=10, tensorboard=False)
    path = tmp_path / "imitate.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    whole = train(path, name="whole", output_dir=tmp_path, handle_signals=False)

    stop = StopAt(25)  # in the second of the 3 rounds
    stopped = train(path, name="stopped", output_dir=tmp_path, handle_signals=False, callbacks=[stop])
    assert stopped.result is not None and stopped.result.interrupted and not stopped.result.completed
    assert stopped.result.imitation_stopped == 25 and stop.calls[-1] == 25 and stopped.result.global_step == 0
    assert list((stopped.path / "checkpoints").glob("*.pt")) == []
    meta = json.loads((stopped.path / "metadata.json").read_text(encoding="utf-8"))
    assert meta["status"] == "interrupted" and meta["stopped"] == "during the imitation"
    assert meta["imitation_steps_done"] == 25

    resumed = train(resume=stopped.path, handle_signals=False)
    assert resumed.result is not None and resumed.result.completed and resumed.resumed_from is None
    records = [json.loads(line) for line in (stopped.path / "metrics.jsonl").read_text(encoding="utf-8").splitlines()]
    assert [r["round"] for r in records if r["type"] == "imitation"] == [1, 2, 3]  # all of it, once
    a = ckpt.load(whole.path / "checkpoints" / "phase-1.pt")
    b = ckpt.load(stopped.path / "checkpoints" / "phase-1.pt")
    assert a["counters"] == b["counters"]
    policy_a, policy_b = a["agent"]["policy"], b["agent"]["policy"]
    assert policy_a.keys() == policy_b.keys() and all(torch.equal(policy_a[k], policy_b[k]) for k in policy_a)


def test_the_first_ctrl_c_stops_the_imitation_after_its_step():
    from semx.training.callbacks import StopOnSignal

    stopper = StopOnSignal()
    assert stopper.on_imitation(None, 3, 10) is True
    stopper.signum = 2  # what its handler sets on the first signal
    assert stopper.on_imitation(None, 4, 10) is False
