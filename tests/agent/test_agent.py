"""DDPG and its noise on plain gymnasium Box envs: shapes, targets, learning, determinism."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from semx.agent import DDPG, GaussianNoise, LinearSchedule, OUNoise, ReplayBuffer, make_noise
from semx.spec import AgentSpec, NoiseSpec
from tests.helpers.bandit import best, train_bandit

torch.set_num_threads(1)


class Reach(gym.Env):
    """One-step episodes: observe a point in [-1, 1]², earn -‖a − point‖². The best actor is μ(s) = s."""

    observation_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
    action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.point = self.np_random.uniform(-0.8, 0.8, 2).astype(np.float32)
        return self.point, {}

    def step(self, action):
        reward = -float(np.sum((np.asarray(action) - self.point) ** 2))
        return self.point, reward, True, False, {}


def tiny_agent(obs_space, act_space, **kw):
    torch.manual_seed(0)
    spec = AgentSpec(actor_hidden=[32], critic_hidden=[32], actor_lr=3e-3, critic_lr=3e-3, **kw)
    return DDPG.from_spaces(obs_space, act_space, spec)


def test_actions_stay_in_the_box_and_follow_its_scale():
    env = gym.make("Pendulum-v1")  # action box [-2, 2]
    agent = tiny_agent(env.observation_space, env.action_space)
    obs, _ = env.reset(seed=0)
    for scale in (0.0, 10.0):
        a = agent.act(obs, np.full(1, scale))
        assert a.shape == (1,) and -2.0 <= a[0] <= 2.0
    assert agent.act(obs, np.full(1, 10.0))[0] == pytest.approx(2.0)


def test_non_box_spaces_are_refused():
    with pytest.raises(TypeError, match="Box action"):
        tiny_agent(spaces.Box(0, 1, (3,)), spaces.Discrete(4))


def test_update_returns_losses_and_moves_targets_by_tau():
    env = Reach()
    agent = tiny_agent(env.observation_space, env.action_space, tau=0.1)
    buf = ReplayBuffer(64, (2,), 2, rng=np.random.default_rng(0))
    rng = np.random.default_rng(1)
    for _ in range(32):
        obs, _ = env.reset(seed=int(rng.integers(1 << 30)))
        a = rng.uniform(-1, 1, 2)
        nxt, r, term, trunc, _ = env.step(a)
        buf.add(obs, a, r, nxt, term, trunc)
    before = [p.clone() for p in agent.actor_target.parameters()]
    online_before = [p.clone() for p in agent.actor.parameters()]
    losses = agent.update(buf.sample(16))
    assert set(losses) == {"critic", "actor", "q_mean", "preact_abs"} and all(np.isfinite(list(losses.values())))
    for t0, t1, s0, s1 in zip(before, agent.actor_target.parameters(), online_before, agent.actor.parameters()):
        # θ' ← 0.1 θ_new + 0.9 θ'_old, and the online actor did move
        assert torch.allclose(t1, 0.1 * s1.detach() + 0.9 * t0, atol=1e-6)
        assert not torch.equal(s0, s1)


def test_learns_the_reach_task():
    from semx.training.collectors import Collector
    from semx.training.learner import Learner

    env = Reach()
    agent = tiny_agent(env.observation_space, env.action_space)
    buf = ReplayBuffer(5000, (2,), 2, rng=np.random.default_rng(0))
    noise = GaussianNoise(2, LinearSchedule(0.3, 0.05, 1500), np.random.default_rng(2))
    collector = Collector(env, agent, buf, noise, seed=0, learning_starts=200)
    learner = Learner(agent, buf, batch_size=64, learning_starts=200)
    for step in range(1500):
        collector.step(step)
        learner.after_env_step(step + 1)
    pts = np.random.default_rng(3).uniform(-0.8, 0.8, (50, 2)).astype(np.float32)
    err = np.mean([np.sum((agent.act(p) - p) ** 2) for p in pts])
    assert err < 0.05, err  # a random actor scores about 0.8


def test_same_seed_same_updates():
    def run():
        env = Reach()
        agent = tiny_agent(env.observation_space, env.action_space)
        buf = ReplayBuffer(500, (2,), 2, rng=np.random.default_rng(0))
        for i in range(100):
            obs, _ = env.reset(seed=i)
            a = np.random.default_rng(i).uniform(-1, 1, 2)
            nxt, r, term, trunc, _ = env.step(a)
            buf.add(obs, a, r, nxt, term, trunc)
        return [agent.update(buf.sample(32))["critic"] for _ in range(20)]

    assert run() == run()


def test_state_dict_round_trip():
    env = Reach()
    a = tiny_agent(env.observation_space, env.action_space)
    torch.manual_seed(5)
    b = DDPG.from_spaces(env.observation_space, env.action_space, AgentSpec(actor_hidden=[32], critic_hidden=[32]))
    b.load_state_dict(a.state_dict())
    obs = np.array([0.3, -0.2], dtype=np.float32)
    assert np.array_equal(a.act(obs), b.act(obs))


def test_noise_schedules_and_processes():
    sched = LinearSchedule(0.3, 0.1, 100)
    assert sched(0) == pytest.approx(0.3) and sched(50) == pytest.approx(0.2) and sched(1000) == pytest.approx(0.1)
    assert LinearSchedule(0.3, 0.1, 0)(500) == pytest.approx(0.3)
    g = make_noise(NoiseSpec(kind="gaussian", sigma=0.5, sigma_final=0.5), 4, np.random.default_rng(0))
    samples = np.array([g(0) for _ in range(4000)])
    assert samples.std() == pytest.approx(0.5, rel=0.05)
    ou = make_noise(NoiseSpec(kind="ou", sigma=0.2, sigma_final=0.2, theta=0.15), 4, np.random.default_rng(0))
    assert isinstance(ou, OUNoise)
    xs = np.array([ou(0) for _ in range(4000)])
    lag1 = np.corrcoef(xs[:-1, 0], xs[1:, 0])[0, 1]
    assert lag1 > 0.7  # OU is temporally correlated, unlike Gaussian noise
    state = ou.state_dict()
    after = ou(0)
    ou.load_state_dict(state)
    assert np.array_equal(ou(0), after)
    ou.reset()
    assert np.all(ou.x == 0)


class EdgeSeeker(gym.Env):
    """One-step episodes whose reward rises towards the box edge: r = a₀ − a₁ − a₂ − a₃.

    The greedy actor saturates its tanh at once, the case where plain DDPG's pre-activations run
    away (the argmax-of-a-4-vector collapse of `semx train`).
    """

    observation_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
    action_space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.obs = self.np_random.uniform(-1, 1, 3).astype(np.float32)
        return self.obs, {}

    def step(self, action):
        a = np.asarray(action)
        return self.obs, float(a[0] - a[1:].sum()), True, False, {}


def _preactivation_after_training(action_l2):
    from semx.training.collectors import Collector
    from semx.training.learner import Learner

    env = EdgeSeeker()
    agent = tiny_agent(env.observation_space, env.action_space, action_l2=action_l2)
    buf = ReplayBuffer(2000, (3,), 4, rng=np.random.default_rng(0))
    noise = GaussianNoise(4, LinearSchedule(0.2, 0.2, 0), np.random.default_rng(2))
    collector = Collector(env, agent, buf, noise, seed=0, learning_starts=50)
    learner = Learner(agent, buf, batch_size=32, learning_starts=50)
    for step in range(600):
        collector.step(step)
        losses = learner.after_env_step(step + 1)
    return losses["preact_abs"]


def test_action_l2_keeps_the_tanh_out_of_saturation():
    # Without the penalty Adam keeps pushing the saturated pre-activations outwards; with it they
    # settle where the penalty's pull balances the critic's (vanishing) gradient through the tanh.
    plain, penalised = _preactivation_after_training(0.0), _preactivation_after_training(0.01)
    assert plain > 4.0, plain  # tanh(4) = 0.9993: saturated
    assert penalised < 3.0 and penalised < 0.65 * plain, (penalised, plain)


def test_epsilon_exploration_flips_a_saturated_argmax():
    """Gaussian noise of σ 0.3 never changes the argmax of [-1, -1, 1, -1]; ε-random actions do."""
    from semx.training.collectors import Collector

    env = EdgeSeeker()
    agent = tiny_agent(env.observation_space, env.action_space)
    with torch.no_grad():  # a saturated actor: always [-1, -1, 1, -1]
        last = agent.actor.net[-1]
        last.weight.zero_()
        last.bias.copy_(torch.tensor([-50.0, -50.0, 50.0, -50.0]))
    noise = GaussianNoise(4, LinearSchedule(0.3, 0.3, 0), np.random.default_rng(2))

    def executed(epsilon):
        buf = ReplayBuffer(600, (3,), 4, rng=np.random.default_rng(0))
        collector = Collector(env, agent, buf, noise, seed=0, learning_starts=0, epsilon=epsilon)
        for step in range(400):
            collector.step(step)
        return np.bincount(buf.actions[:400].argmax(1), minlength=4)

    assert list(executed(None)) == [0, 0, 400, 0]
    counts = executed(LinearSchedule(0.2, 0.2, 0))
    assert all(c > 0 for c in np.delete(counts, 2)), counts  # ε = 0.2: ~20 of each other action
    assert 300 < counts[2] < 380, counts


def test_onehot_critic_sees_only_the_executed_action():
    spaces4 = spaces.Box(0.0, 1.0, (3,), dtype=np.float32), spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
    agent = tiny_agent(*spaces4, critic_action="onehot")
    obs = torch.rand(2, 3)
    a1 = torch.tensor([[0.9, 0.1, -1.0, -1.0]] * 2)
    a2 = torch.tensor([[0.2, 0.1, -0.5, -1.0]] * 2)  # same argmax, other values
    q1 = agent.critic(obs, agent._critic_input(a1))
    q2 = agent.critic(obs, agent._critic_input(a2))
    assert torch.equal(q1, q2)
    cont = tiny_agent(*spaces4)  # the paper's DDPG tells them apart
    assert not torch.equal(cont.critic(obs, cont._critic_input(a1)), cont.critic(obs, cont._critic_input(a2)))


def test_onehot_critic_learns_a_state_dependent_discrete_choice():
    """A contextual bandit over the four actions: the best action is 2 when obs[0] > 0.5, else 0.
    Trained on uniformly random actions, the actor's argmax must follow the state."""
    spaces4 = spaces.Box(0.0, 1.0, (3,), dtype=np.float32), spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
    agent = tiny_agent(*spaces4, critic_action="onehot", gamma=0.0)
    test_obs, chosen = train_bandit(agent)
    assert (chosen == best(test_obs)).mean() > 0.8  # measured 0.91; the continuous critic stays at 0.5


def test_all_actions_gradient_follows_the_critic_on_the_bandit():
    """The same bandit: the actor trained on the expected Q of all four actions picks the right
    one for nearly every state, and its argmax agrees with the critic's."""
    spaces4 = spaces.Box(0.0, 1.0, (3,), dtype=np.float32), spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
    agent = tiny_agent(*spaces4, critic_action="onehot", actor_gradient="all_actions", gamma=0.0)
    test_obs, chosen = train_bandit(agent)
    with torch.no_grad():
        x = torch.as_tensor(test_obs)
        q = torch.stack([agent.critic(x, torch.eye(4)[k].expand(200, -1)) for k in range(4)], -1)
    assert (chosen == best(test_obs)).mean() > 0.9
    assert (chosen == q.argmax(-1).numpy()).mean() > 0.9


def test_all_actions_needs_the_onehot_critic():
    spaces4 = spaces.Box(0.0, 1.0, (3,), dtype=np.float32), spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
    with pytest.raises(ValueError, match="needs critic_action 'onehot'"):
        tiny_agent(*spaces4, actor_gradient="all_actions")


def test_n_step_batch_brings_its_own_discount_to_the_critic_target():
    """A batch's ``discounts`` replaces γ in the target: with zeros the target is the reward."""
    import torch.nn.functional as F

    from semx.agent.buffer import Batch

    torch.manual_seed(0)
    agent = DDPG(3, 2, -np.ones(2), np.ones(2), actor_hidden=(8,), critic_hidden=(8,), gamma=0.99)
    g = torch.Generator().manual_seed(1)
    obs, act, nxt = (torch.randn(16, k, generator=g) for k in (3, 2, 3))
    rew = torch.randn(16, generator=g)
    with torch.no_grad():
        q = agent.critic(obs, act)
        bootstrapped = F.mse_loss(q, rew + 0.99 * agent.critic_target(nxt, agent.actor_target(nxt))).item()
    batch = Batch(obs, act, rew, nxt, torch.zeros(16), discounts=torch.zeros(16))
    with torch.no_grad():
        want = F.mse_loss(q, rew).item()
    assert want != pytest.approx(bootstrapped)
    assert agent.update(batch)["critic"] == pytest.approx(want, rel=1e-5)
