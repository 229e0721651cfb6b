"""The learners: :class:`Learner` samples the replay buffer and updates an off-policy agent after
each env step; :class:`OnPolicyLearner` hands each executed step to an on-policy agent's rollout
(``agent.algo: ppo``), which updates when the rollout is full."""

from __future__ import annotations

from typing import Any

from semx.agent.buffer import ReplayBuffer
from semx.agent.ddpg import DDPG


class Learner:
    """Samples the buffer and updates the agent, ``updates_per_step`` times per env step."""

    def __init__(self, agent: DDPG, buffer: ReplayBuffer, *, batch_size: int, learning_starts: int,
                 updates_per_step: float = 1.0, n_step: int = 1):
        self.agent, self.buffer = agent, buffer
        self.n_step = int(n_step)
        self.batch_size, self.learning_starts = int(batch_size), int(learning_starts)
        self.updates_per_step = float(updates_per_step)
        self.credit = 0.0  # fractional updates owed (e.g. 0.5 per step = one update every 2 steps)

    def after_env_step(self, global_step: int) -> dict[str, float] | None:
        """Run the updates owed after ``global_step`` env steps; return the last losses."""
        if global_step < self.learning_starts or self.buffer.sampleable < 1:
            return None
        self.credit += self.updates_per_step
        losses = None
        while self.credit >= 1.0 - 1e-9:
            self.credit -= 1.0
            batch = self.buffer.sample(self.batch_size, self.agent.device, n_step=self.n_step, gamma=self.agent.gamma)
            losses = self.agent.update(batch)
        return losses

    def end_phase(self) -> dict[str, float] | None:
        """A phase ends: nothing to do (the buffer is re-weighted when the next phase starts)."""
        return None

    def state_dict(self) -> dict[str, Any]:
        return {"credit": self.credit}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.credit = float(state["credit"])


class OnPolicyLearner:
    """Feeds each step the collector stored (the buffer's newest transition, the action as the
    env executed it) to an on-policy agent (:class:`~semx.agent.ppo.PPOAgent`)."""

    def __init__(self, agent: Any, buffer: ReplayBuffer):
        self.agent, self.buffer = agent, buffer

    def after_env_step(self, global_step: int) -> dict[str, float] | None:
        obs, action, reward, next_obs, terminated, ended = self.buffer.last()
        losses: dict[str, float] | None = self.agent.observe(obs, action, reward, next_obs, terminated, ended)
        return losses

    def end_phase(self) -> dict[str, float] | None:
        """A phase ends: train on the rollout so far, so no update mixes two phases' rewards."""
        out: dict[str, float] | None = self.agent.end_rollout()
        return out

    def state_dict(self) -> dict[str, Any]:
        return {}  # the rollout is the agent's (PPOAgent.state_dict)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Nothing to load: this learner keeps no state of its own (the agent holds the rollout)."""
