"""The contextual bandit the learners' tests train on: states in [0, 1]^3, four actions, reward 1
for the best action (2 when obs[0] > 0.5, else 0), trained from uniformly random actions."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch


def best(obs: np.ndarray) -> np.ndarray:
    """The rewarded action of each state."""
    return np.where(obs[..., 0] > 0.5, 2, 0)


def bandit_batch(n: int, rng: np.random.Generator) -> Any:
    """``n`` one-step transitions with random actions (terminal: the target is the reward)."""
    from semx.agent.buffer import Batch

    obs = rng.uniform(0, 1, (n, 3)).astype(np.float32)
    actions = rng.uniform(-1, 1, (n, 4)).astype(np.float32)
    rewards = (actions.argmax(1) == best(obs)).astype(np.float32)
    t = torch.as_tensor
    return Batch(t(obs), t(actions), t(rewards), t(obs), torch.ones(n))


def train_bandit(agent: Any, updates: int = 1500) -> tuple[np.ndarray, np.ndarray]:
    """Train an off-policy learner's ``update`` on the bandit; the 200 test states and its greedy choices."""
    rng = np.random.default_rng(0)
    for _ in range(updates):
        agent.update(bandit_batch(64, rng))
    test_obs = rng.uniform(0, 1, (200, 3)).astype(np.float32)
    return test_obs, np.array([agent.act(o).argmax() for o in test_obs])


def random_transitions(seed: int, n: int = 16) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(obs, next_obs, actions, rewards)`` of ``n`` random transitions, for checking a learner's target."""
    g = torch.Generator().manual_seed(seed)
    obs, nxt = torch.rand(n, 3, generator=g), torch.rand(n, 3, generator=g)
    return obs, nxt, torch.rand(n, 4, generator=g) * 2 - 1, torch.randn(n, generator=g)
