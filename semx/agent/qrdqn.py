"""QR-DQN (Dabney et al. 2018) with sb3-contrib's quantile network and loss, in semx's DQN loop.

sb3-contrib's ``QRDQN`` samples its own replay buffer, which holds one scalar reward per step;
semx's buffer keeps the raw reward terms, so a phase change re-weights what is stored and n-step
returns are summed from the re-weighted rewards (``agent.relabel``, ``agent.n_step``). This
learner therefore takes sb3-contrib's ``QRDQNPolicy`` (the quantile network, its target and their
optimiser, built as ``QRDQN`` builds them) and its ``quantile_huber_loss``, and runs the update
that ``QRDQN.train()`` runs on a batch of semx's buffer: the target network's quantiles at its
greedy action (its mean over quantiles), ``r + γ^m (1 − d) θ'``, the quantile Huber loss summed
over quantiles, gradients clipped to norm 10, then a Polyak step with ``agent.tau``.

Acting, ε-greedy exploration, the query mask and checkpoints are :class:`~semx.agent.dqn.DQN`'s:
its Q values are the mean of each action's quantiles. Needs sb3-contrib
(``pip install 'semx[sb3]'``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from semx.agent.buffer import Batch
from semx.agent.ddpg import _guard_finite, polyak, resolve_device
from semx.agent.dqn import DQN, MAX_GRAD_NORM


class _MeanQ(nn.Module):
    """Q values from a quantile network: the mean of each action's quantiles."""

    def __init__(self, quantile_net: nn.Module):
        super().__init__()
        self.quantile_net = quantile_net

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.quantile_net(obs).mean(dim=1)
        return out


class QRDQN(DQN):
    """sb3-contrib's quantile networks under :class:`DQN`'s acting and checkpointing."""

    def __init__(self, observation_space: Any, action_space: Any, agent: Any, device: str | None = None):
        try:
            from sb3_contrib.qrdqn.policies import QRDQNPolicy
        except ImportError:
            from semx.errors import SemxError

            raise SemxError("agent.algo 'qrdqn' needs sb3-contrib, which is not installed: "
                            "pip install 'semx[sb3]'") from None
        import gymnasium as gym

        act_dim = int(action_space.shape[0])
        obs_space = gym.spaces.Box(observation_space.low, observation_space.high, dtype=np.float32)
        self.obs_dim, self.act_dim = int(np.prod(observation_space.shape)), act_dim
        self.low = np.asarray(action_space.low, dtype=np.float32).reshape(act_dim)
        self.high = np.asarray(action_space.high, dtype=np.float32).reshape(act_dim)
        self.gamma, self.tau = float(agent.gamma), float(agent.tau)
        self.device = torch.device(resolve_device(device or agent.device))
        lr = float(agent.critic_lr)
        self.policy = QRDQNPolicy(obs_space, gym.spaces.Discrete(act_dim), lambda _: lr,
                                  n_quantiles=int(agent.quantiles), net_arch=list(agent.critic_hidden)).to(self.device)
        self.n_quantiles = int(agent.quantiles)
        self.q = _MeanQ(self.policy.quantile_net)
        self.opt = self.policy.optimizer
        self.updates = 0
        self.query_masked = False

    def networks(self) -> tuple[nn.Module, ...]:
        return (self.policy.quantile_net,)

    @classmethod
    def from_spaces(cls, observation_space: Any, action_space: Any, agent: Any, device: str | None = None) -> QRDQN:
        for what, space in (("observation", observation_space), ("action", action_space)):
            if type(space).__name__ != "Box":
                raise TypeError(f"QRDQN needs a Box {what} space (semx executes the argmax), got {space}")
        return cls(observation_space, action_space, agent, device)

    def update(self, batch: Batch) -> dict[str, float]:
        """One QR-DQN step on a minibatch (its ``discounts`` replace γ for n-step batches)."""
        from sb3_contrib.common.utils import quantile_huber_loss

        n, k = batch.obs.shape[0], self.n_quantiles
        with torch.no_grad():
            next_quantiles = self.policy.quantile_net_target(batch.next_obs)  # (n, k, actions)
            greedy = self._allowed(next_quantiles.mean(dim=1)).argmax(dim=-1)
            next_best = next_quantiles.gather(2, greedy.view(n, 1, 1).expand(n, k, 1)).squeeze(2)
            discount = self.gamma if batch.discounts is None else batch.discounts
            keep = (discount * (1.0 - batch.dones)).view(n, 1)
            target = batch.rewards.view(n, 1) + keep * next_best
        taken = batch.actions.argmax(dim=-1).view(n, 1, 1).expand(n, k, 1)
        current = self.policy.quantile_net(batch.obs).gather(2, taken).squeeze(2)
        loss = quantile_huber_loss(current, target, sum_over_quantiles=True)
        self.opt.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]
        _guard_finite("critic", loss, self.policy.quantile_net)
        nn.utils.clip_grad_norm_(self.policy.quantile_net.parameters(), MAX_GRAD_NORM)
        self.opt.step()
        polyak(self.policy.quantile_net_target, self.policy.quantile_net, self.tau)
        self.updates += 1
        return {"critic": float(loss.item()), "q_mean": float(current.mean().item())}

    def state_dict(self) -> dict[str, Any]:
        return {"algo": "qrdqn", "policy": self.policy.state_dict(), "opt": self.opt.state_dict(),
                "updates": self.updates, "obs_dim": self.obs_dim, "act_dim": self.act_dim}

    def load_state_dict(self, state: dict[str, Any], *, networks_only: bool = False) -> None:
        if state.get("algo") != "qrdqn":
            held = state.get("algo") or ("a DDPG actor and critic" if "actor" in state else "another agent")
            raise KeyError(f"the checkpoint holds no QR-DQN (agent.algo differs: it holds {held})")
        self.policy.load_state_dict(state["policy"])
        if not networks_only:
            self.opt.load_state_dict(state["opt"])
        self.updates = int(state.get("updates", 0))
