"""The double DQN beside DDPG: its acting vector, what it learns, its target and its state."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from gymnasium import spaces

from semx.agent.buffer import Batch
from semx.agent.algos import make_agent
from semx.agent.dqn import DQN
from semx.agent.ddpg import DDPG
from semx.spec import AgentSpec
from tests.helpers.bandit import best, random_transitions, train_bandit

torch.set_num_threads(1)
SPACES = spaces.Box(0.0, 1.0, (3,), dtype=np.float32), spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)


def tiny_dqn(**kw):
    torch.manual_seed(0)
    return make_agent(*SPACES, AgentSpec(algo="dqn", critic_hidden=[32], critic_lr=3e-3, **kw))


def test_agent_algo_picks_the_learner_and_dqn_acts_with_plus_one_at_its_best_action():
    assert isinstance(make_agent(*SPACES, AgentSpec()), DDPG)
    agent = tiny_dqn()
    assert isinstance(agent, DQN)
    obs = np.array([0.2, 0.5, 0.9], dtype=np.float32)
    a = agent.act(obs)
    assert sorted(a.tolist()) == [-1.0, -1.0, -1.0, 1.0] and a.argmax() == agent.q_values(obs).argmax()
    agent.query_masked = True
    with torch.no_grad():  # make the query the best action: masked, it is never chosen
        agent.q[-1].bias[:] = torch.tensor([0.0, 0.0, 0.0, 100.0])
    assert agent.act(obs).argmax() != 3 and agent.act(obs, noise=np.array([0, 0, 0, 5.0]))[3] == -1.0


def test_dqn_learns_a_state_dependent_discrete_choice():
    """The contextual bandit of DDPG's tests (best action 2 when obs[0] > 0.5, else 0), trained on
    random actions: DQN's greedy action follows the state (DDPG's continuous critic: 0.5)."""
    test, chosen = train_bandit(tiny_dqn(gamma=0.0))
    assert (chosen == best(test)).mean() > 0.9


def test_dqn_target_uses_the_batch_discount_and_the_online_nets_choice():
    agent = tiny_dqn(gamma=0.99)
    obs, nxt, act, rew = random_transitions(1)
    with torch.no_grad():
        q = agent.q(obs).gather(-1, act.argmax(-1, keepdim=True)).squeeze(-1)
        pick = agent.q(nxt).argmax(-1, keepdim=True)
        boot = F.smooth_l1_loss(q, rew + 0.99 * agent.q_target(nxt).gather(-1, pick).squeeze(-1)).item()
    assert agent.update(Batch(obs, act, rew, nxt, torch.zeros(16)))["critic"] == pytest.approx(boot, rel=1e-5)
    agent = tiny_dqn(gamma=0.99)
    with torch.no_grad():
        q = agent.q(obs).gather(-1, act.argmax(-1, keepdim=True)).squeeze(-1)
    got = agent.update(Batch(obs, act, rew, nxt, torch.zeros(16), discounts=torch.zeros(16)))["critic"]
    assert got == pytest.approx(F.smooth_l1_loss(q, rew).item(), rel=1e-5)


def test_dqn_state_round_trips_and_refuses_a_ddpg_checkpoint():
    agent, other = tiny_dqn(), tiny_dqn()
    with torch.no_grad():
        for p in other.q.parameters():
            p.add_(1.0)
    other.load_state_dict(agent.state_dict())
    obs = np.array([0.3, 0.3, 0.3], dtype=np.float32)
    assert np.array_equal(agent.q_values(obs), other.q_values(obs))
    ddpg = make_agent(*SPACES, AgentSpec(actor_hidden=[32], critic_hidden=[32]))
    with pytest.raises(KeyError, match="holds no DQN"):
        other.load_state_dict(ddpg.state_dict())
