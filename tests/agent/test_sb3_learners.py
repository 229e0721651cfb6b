"""The stable-baselines3 learners behind agent.algo: PPO and MaskablePPO (semx/agent/ppo.py) and
QR-DQN with sb3-contrib's quantile network (semx/agent/qrdqn.py)."""

import numpy as np
import pytest
import torch
from gymnasium import spaces

from semx.agent.algos import make_agent
from semx.agent.buffer import Batch
from semx.agent.ppo import PPOAgent
from semx.agent.qrdqn import QRDQN
from semx.spec import AgentSpec
from tests.helpers.bandit import best, random_transitions, train_bandit

pytest.importorskip("sb3_contrib")
torch.set_num_threads(1)
SPACES = spaces.Box(0.0, 1.0, (3,), dtype=np.float32), spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)


def ppo(algo="ppo", **kw):
    torch.manual_seed(0)
    settings = {"n_steps": 64, "batch_size": 32, "n_epochs": 4, "lr": 3e-3, "hidden": [32], **kw}
    return make_agent(*SPACES, AgentSpec(algo=algo, gamma=0.0, ppo=settings))


def bandit_steps(agent, n, rng):
    """``n`` one-step episodes of the bandit, acting as the trainer does (sampling); the losses."""
    out = []
    for _ in range(n):
        obs = rng.uniform(0, 1, 3).astype(np.float32)
        action = agent.act(obs, noise=np.zeros(4))
        reward = float(action.argmax() == best(obs))
        losses = agent.observe(obs, action, reward, obs, True, True)
        if losses:
            out.append(losses)
    return out


def test_ppo_acts_with_plus_one_at_one_action_and_learns_the_bandit():
    agent = ppo()
    assert isinstance(agent, PPOAgent)
    rng = np.random.default_rng(0)
    obs = np.array([0.9, 0.1, 0.1], dtype=np.float32)
    a = agent.act(obs)
    assert sorted(a.tolist()) == [-1.0, -1.0, -1.0, 1.0]
    assert a.argmax() == agent.probabilities(obs).argmax()  # greedy: the most probable action
    losses = bandit_steps(agent, 64 * 40, rng)
    assert len(losses) == 40 and agent.rollouts == 40  # one PPO.train() per full rollout
    assert {"actor", "critic", "entropy", "approx_kl"} <= set(losses[-1])
    test = rng.uniform(0, 1, (200, 3)).astype(np.float32)
    chosen = np.array([agent.act(o).argmax() for o in test])
    assert (chosen == best(test)).mean() > 0.9


def test_sampling_is_seeded_and_end_rollout_trains_on_a_partial_rollout():
    agent = ppo()
    obs = np.array([0.5, 0.5, 0.5], dtype=np.float32)
    draws = [agent.sample(obs, np.random.default_rng(7)).argmax() for _ in range(3)]
    assert len(set(draws)) == 1  # the same generator state, the same draw
    many = {int(agent.sample(obs, np.random.default_rng(s)).argmax()) for s in range(40)}
    assert len(many) > 1  # an untrained policy is not deterministic
    before = [p.detach().clone() for p in agent.policy.parameters()]
    bandit_steps(agent, 10, np.random.default_rng(0))
    assert agent.model.rollout_buffer.pos == 10
    assert agent.end_rollout() is not None and agent.model.rollout_buffer.pos == 0
    assert any(not torch.equal(a, b) for a, b in zip(before, agent.policy.parameters()))
    assert agent.end_rollout() is None  # nothing left to train on


def test_a_truncated_step_bootstraps_its_reward_with_the_value_of_the_next_state():
    agent = make_agent(*SPACES, AgentSpec(algo="ppo", gamma=0.9, ppo={"n_steps": 8, "hidden": [8]}))
    obs, nxt = np.full(3, 0.2, dtype=np.float32), np.full(3, 0.7, dtype=np.float32)
    agent.observe(obs, agent.act(obs), 1.0, nxt, False, True)  # time limit: ended, not terminated
    agent.observe(obs, agent.act(obs), 1.0, nxt, True, True)  # terminated: no bootstrap
    v = float(agent._value(nxt).item())
    rewards = agent.model.rollout_buffer.rewards[:2, 0]
    assert rewards[0] == pytest.approx(1.0 + 0.9 * v, rel=1e-5) and rewards[1] == pytest.approx(1.0)
    assert agent.model.rollout_buffer.episode_starts[1, 0] == 1.0


def test_maskable_ppo_never_picks_a_masked_query_and_keeps_the_mask_for_its_update():
    agent = ppo("maskable-ppo")
    with torch.no_grad():  # make the query the most probable action
        agent.policy.action_net.bias[:] = torch.tensor([0.0, 0.0, 0.0, 50.0])
    obs = np.array([0.2, 0.2, 0.2], dtype=np.float32)
    assert agent.act(obs).argmax() == 3
    agent.query_masked = True
    rng = np.random.default_rng(0)
    assert all(agent.act(obs, noise=np.zeros(4)).argmax() != 3 for _ in range(50))
    assert agent.act(obs).argmax() != 3
    agent.observe(obs, agent.act(obs), 0.0, obs, True, True)
    assert agent.model.rollout_buffer.action_masks[0, 0].tolist() == [1.0, 1.0, 1.0, 0.0]
    bandit_steps(agent, 63, rng)  # fills the rollout: MaskablePPO.train() runs on the masks
    assert agent.rollouts == 1


def test_ppo_state_round_trips_mid_rollout_and_refuses_another_learners_checkpoint():
    agent = ppo()
    bandit_steps(agent, 64 + 20, np.random.default_rng(1))
    state = agent.state_dict()
    other = ppo()
    other.load_state_dict(state)
    obs = np.array([0.3, 0.6, 0.1], dtype=np.float32)
    assert np.allclose(agent.probabilities(obs), other.probabilities(obs))
    assert other.model.rollout_buffer.pos == 20 and other.rollouts == 1
    assert np.array_equal(other.model.rollout_buffer.rewards[:20], agent.model.rollout_buffer.rewards[:20])
    assert other.rng.bit_generator.state == agent.rng.bit_generator.state
    ddpg = make_agent(*SPACES, AgentSpec(actor_hidden=[8], critic_hidden=[8]))
    with pytest.raises(KeyError, match="holds no ppo policy"):
        other.load_state_dict(ddpg.state_dict())


def qrdqn(**kw):
    torch.manual_seed(0)
    return make_agent(*SPACES, AgentSpec(algo="qrdqn", critic_hidden=[32], critic_lr=3e-3, quantiles=8, **kw))


def test_qrdqn_learns_the_bandit_through_semx_batches():
    agent = qrdqn(gamma=0.0)
    assert isinstance(agent, QRDQN)
    test, chosen = train_bandit(agent)
    assert (chosen == best(test)).mean() > 0.9
    q = agent.q_values(test[0])
    with torch.no_grad():
        quantiles = agent.policy.quantile_net(torch.as_tensor(test[:1]))
    assert quantiles.shape == (1, 8, 4) and np.allclose(q, quantiles.mean(1)[0].numpy(), atol=1e-6)


def test_qrdqn_target_is_sb3_contribs_quantile_huber_loss_with_the_batch_discount():
    from sb3_contrib.common.utils import quantile_huber_loss

    agent = qrdqn(gamma=0.99)
    obs, nxt, act, rew = random_transitions(2)
    with torch.no_grad():
        cur = agent.policy.quantile_net(obs).gather(2, act.argmax(-1).view(16, 1, 1).expand(16, 8, 1)).squeeze(2)
    expected = quantile_huber_loss(cur, rew.view(16, 1).expand(16, 8), sum_over_quantiles=True).item()
    got = agent.update(Batch(obs, act, rew, nxt, torch.zeros(16), discounts=torch.zeros(16)))["critic"]
    assert got == pytest.approx(expected, rel=1e-5)  # discount 0: the target is the reward alone
    other = qrdqn()
    other.load_state_dict(agent.state_dict())
    assert np.array_equal(other.q_values(np.ones(3, dtype=np.float32)), agent.q_values(np.ones(3, dtype=np.float32)))
    with pytest.raises(KeyError, match="holds no QR-DQN"):
        other.load_state_dict(make_agent(*SPACES, AgentSpec(algo="dqn", critic_hidden=[8])).state_dict())


def test_sampled_evaluation_draws_from_the_ppo_policy_seeded_per_episode():
    from semx.evaluation.episodes import AgentPolicy, SampledAgentPolicy

    agent = ppo()
    spec = AgentSpec()
    obs = np.array([0.5, 0.5, 0.5], dtype=np.float32)

    def episode(seed):
        policy = SampledAgentPolicy(agent, "phase-1", spec.noise)
        policy.reset(seed)
        return [int(policy(obs, None).argmax()) for _ in range(30)]

    assert episode(3) == episode(3) and episode(3) != episode(4)
    assert len(set(episode(3))) > 1  # drawn from the policy, not its most probable action
    greedy = AgentPolicy(agent, "phase-1")
    assert {int(greedy(obs, None).argmax()) for _ in range(5)} == {int(agent.probabilities(obs).argmax())}


@pytest.mark.parametrize("algo, package", [("ppo", "stable-baselines3"), ("maskable-ppo", "sb3-contrib"),
                                           ("qrdqn", "sb3-contrib")])
def test_a_missing_library_is_one_clear_error(monkeypatch, algo, package):
    import sys

    from semx.errors import SemxError

    for name in [m for m in sys.modules if m.startswith(package.replace("-", "_"))]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, package.replace("-", "_"), None)  # import raises ImportError
    # stable-baselines3 is one of semx's own requirements; sb3-contrib is the `sb3` extra
    fix = "pip install stable-baselines3 \\(semx needs it\\)" if package == "stable-baselines3" else r"pip install 'semx\[sb3\]'"
    with pytest.raises(SemxError, match=rf"agent.algo '{algo}' needs {package}, which is not installed: {fix}$"):
        make_agent(*SPACES, AgentSpec(algo=algo))
