"""A double DQN (van Hasselt et al. 2016) over semx's four discrete actions, beside the paper's DDPG.

semx's env executes the argmax of a continuous 4-vector, so this learner speaks that interface:
:meth:`DQN.act` returns +1 at the action with the highest Q value and -1 elsewhere, and
:meth:`DQN.update` reads a stored action vector's argmax as the action taken (the executed vector
the collector stores, random ε actions included). Everything around the learner is DDPG's: the
curriculum and its re-weighted buffer, n-step returns (``agent.n_step``), ε-greedy exploration
(``agent.noise.epsilon``; added Gaussian noise seldom flips a ±1 vector's argmax), checkpoints,
``--resume``, env workers and evaluation.

The Q-network is an MLP of ``agent.critic_hidden`` with one output per action, trained with the
Huber loss on ``r + γ^m (1 − d) Q'(s', argmax_a Q(s', a))`` (the online net picks, the target net
scores), Adam at ``agent.critic_lr``, gradients clipped to norm 10, and a Polyak-averaged target
net (``agent.tau``). With ``query_masked`` (``env.mask_query``) the query is never chosen, in
acting or in the target.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from semx.agent.buffer import Batch
from semx.agent.ddpg import QUERY, _guard_finite, box_action, mlp, polyak

#: the gradient norm each update is clipped to (the usual DQN setting)
MAX_GRAD_NORM = 10.0


class DQN:
    """Q-network, its target and optimiser. Build with :meth:`from_spaces`."""

    def __init__(self, obs_dim: int, act_dim: int, low: np.ndarray, high: np.ndarray, *,
                 hidden: Sequence[int] = (256, 256), lr: float = 1e-3, gamma: float = 0.99, tau: float = 0.005,
                 device: str | torch.device = "cpu"):
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.low = np.asarray(low, dtype=np.float32).reshape(act_dim)
        self.high = np.asarray(high, dtype=np.float32).reshape(act_dim)
        self.gamma, self.tau = float(gamma), float(tau)
        self.device = torch.device(device)
        self.q: nn.Module = mlp([obs_dim, *hidden, act_dim]).to(self.device)
        self.q_target = mlp([obs_dim, *hidden, act_dim]).to(self.device)
        self.q_target.load_state_dict(self.q.state_dict())
        self.opt: torch.optim.Optimizer = torch.optim.Adam(self.q.parameters(), lr=lr)
        self.updates = 0
        #: set by the trainer per phase (``env.mask_query``): the env does not execute a query
        self.query_masked = False

    def networks(self) -> tuple[nn.Module, ...]:
        """The trained network (its target aside): what a run counts and evaluation puts in eval mode."""
        return (self.q,)

    @classmethod
    def from_spaces(cls, observation_space: Any, action_space: Any, agent: Any, device: str | None = None) -> DQN:
        """Build for a Box observation space and semx's Box action space from an ``AgentSpec``."""
        from semx.agent.ddpg import resolve_device

        for what, space in (("observation", observation_space), ("action", action_space)):
            if type(space).__name__ != "Box":
                raise TypeError(f"DQN needs a Box {what} space (semx executes the argmax), got {space}")
        return cls(int(np.prod(observation_space.shape)), int(action_space.shape[0]), action_space.low,
                   action_space.high, hidden=agent.critic_hidden, lr=agent.critic_lr, gamma=agent.gamma,
                   tau=agent.tau, device=resolve_device(device or agent.device))

    # -- acting ---------------------------------------------------------------------------

    def _allowed(self, q: torch.Tensor) -> torch.Tensor:
        if not self.query_masked:
            return q
        q = q.clone()
        q[..., QUERY] = -torch.inf
        return q

    @torch.no_grad()
    def act(self, obs: np.ndarray, noise: np.ndarray | None = None) -> np.ndarray:
        """+1 at the greedy action, -1 elsewhere, plus ``noise`` in units of the half-range."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(1, -1), device=self.device)
        best = int(self._allowed(self.q(x))[0].argmax())
        action = self.low.copy()
        action[best] = self.high[best]
        return box_action(action, noise, self.low, self.high, self.query_masked)

    @torch.no_grad()
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q(s, ·) of one observation (for inspection)."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(1, -1), device=self.device)
        values: np.ndarray = self.q(x)[0].cpu().numpy()
        return values

    # -- learning -------------------------------------------------------------------------

    def update(self, batch: Batch) -> dict[str, float]:
        """One double-DQN step on a minibatch (its ``discounts`` replace γ for n-step batches)."""
        taken = batch.actions.argmax(dim=-1)
        with torch.no_grad():
            pick = self._allowed(self.q(batch.next_obs)).argmax(dim=-1, keepdim=True)
            next_q = self.q_target(batch.next_obs).gather(-1, pick).squeeze(-1)
            discount = self.gamma if batch.discounts is None else batch.discounts
            target = batch.rewards + discount * (1.0 - batch.dones) * next_q
        q = self.q(batch.obs).gather(-1, taken.unsqueeze(-1)).squeeze(-1)
        loss = F.smooth_l1_loss(q, target)
        self.opt.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]  # torch leaves Tensor.backward unannotated
        _guard_finite("critic", loss, self.q)
        nn.utils.clip_grad_norm_(self.q.parameters(), MAX_GRAD_NORM)
        self.opt.step()
        polyak(self.q_target, self.q, self.tau)
        self.updates += 1
        return {"critic": float(loss.item()), "q_mean": float(q.mean().item())}

    # -- checkpointing --------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        return {"algo": "dqn", "q": self.q.state_dict(), "q_target": self.q_target.state_dict(),
                "opt": self.opt.state_dict(), "updates": self.updates, "obs_dim": self.obs_dim,
                "act_dim": self.act_dim}

    def load_state_dict(self, state: dict[str, Any], *, networks_only: bool = False) -> None:
        if state.get("algo") != "dqn":
            raise KeyError("the checkpoint holds no DQN (agent.algo differs: it holds "
                           f"{'a DDPG actor and critic' if 'actor' in state else 'another agent'})")
        self.q.load_state_dict(state["q"])
        self.q_target.load_state_dict(state.get("q_target", state["q"]))
        if not networks_only and "opt" in state:
            self.opt.load_state_dict(state["opt"])
        self.updates = int(state.get("updates", 0))

