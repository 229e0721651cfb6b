"""The learners ``agent.algo`` names, built for an env's spaces.

* off-policy, through semx's replay buffer and :class:`~semx.training.learner.Learner`: ``ddpg``
  (the paper's, :mod:`semx.agent.ddpg`), ``dqn`` (:mod:`semx.agent.dqn`) and ``qrdqn``
  (:mod:`semx.agent.qrdqn`, sb3-contrib's networks and loss);
* on-policy, through :class:`~semx.training.learner.OnPolicyLearner`: ``ppo`` and
  ``maskable-ppo`` (:mod:`semx.agent.ppo`, stable-baselines3's and sb3-contrib's).
"""

from __future__ import annotations

from typing import Any

#: the algorithms that learn from their own rollouts, not from the replay buffer
ON_POLICY = frozenset({"ppo", "maskable-ppo"})


def is_on_policy(agent: Any) -> bool:
    return getattr(agent, "algo", "ddpg") in ON_POLICY


def make_agent(observation_space: Any, action_space: Any, agent: Any, device: str | None = None) -> Any:
    """The learner ``agent.algo`` names, for these spaces, from an ``AgentSpec``."""
    algo = getattr(agent, "algo", "ddpg")
    if algo in ON_POLICY:
        from semx.agent.ppo import PPOAgent

        return PPOAgent(observation_space, action_space, agent, device)
    if algo == "qrdqn":
        from semx.agent.qrdqn import QRDQN

        return QRDQN.from_spaces(observation_space, action_space, agent, device)
    if algo == "dqn":
        from semx.agent.dqn import DQN

        return DQN.from_spaces(observation_space, action_space, agent, device)
    from semx.agent.ddpg import DDPG

    return DDPG.from_spaces(observation_space, action_space, agent, device)
