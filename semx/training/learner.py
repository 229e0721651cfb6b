"""The learner: it samples the replay buffer and updates the agent after each env step."""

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

    def state_dict(self) -> dict[str, Any]:
        return {"credit": self.credit}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.credit = float(state["credit"])
