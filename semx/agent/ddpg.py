"""DDPG (Lillicrap et al. 2015) as the paper's decision module (Section 3.2, eq. 5).

The actor maps a state to a continuous action through a tanh output, scaled to the action
box; in semx that box is ``[-1, 1]^4`` and the env executes the argmax as one of the four
discrete actions. The critic scores ``Q(s, a)`` of the continuous vector. Both have target
copies that follow by Polyak averaging with factor τ, and both train with Adam. The whole
update is :meth:`DDPG.update`; it works for any gymnasium env with Box observations and actions.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from semx.agent.buffer import Batch
from semx.protocols import Action


#: what the critic sees of an action (see :meth:`DDPG._critic_input`)
CRITIC_ACTIONS = ("continuous", "onehot")
#: how the actor's loss reaches it under ``critic_action: onehot`` (see :meth:`DDPG._actor_q`)
ACTOR_GRADIENTS = ("straight_through", "all_actions")
#: softmax temperature of the straight-through gradient for ``critic_action: onehot``; the actor's
#: outputs lie in [-1, 1], so 0.5 keeps the softmax far from flat and far from saturated
ONEHOT_TEMPERATURE = 0.5
#: the index of the VLM-Query action, which ``query_masked`` masks
QUERY = int(Action.QUERY)


class NonFiniteLoss(FloatingPointError):
    """A loss or its gradient is NaN or infinite; raised before the optimiser step would use it."""

    def __init__(self, which: str, value: float):
        self.which, self.value = which, value
        super().__init__(f"the {which} loss is {value} (or its gradient is not finite)")


def _guard_finite(which: str, loss: torch.Tensor, net: nn.Module) -> None:
    """Raise :class:`NonFiniteLoss` unless ``loss`` and every gradient of ``net`` are finite
    (a finite loss can still overflow a gradient, and Adam would then write NaN weights)."""
    grads = [p.grad for p in net.parameters() if p.grad is not None]
    finite = bool(torch.isfinite(loss))
    if finite and grads:
        finite = bool(torch.isfinite(torch.stack([g.abs().max() for g in grads]).max()))
    if not finite:
        raise NonFiniteLoss(which, float(loss.detach()))


def mlp(sizes: Sequence[int]) -> nn.Sequential:
    """Linear layers with ReLU between them (none after the last)."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """``μ(s) = bias + scale · tanh(MLP(s))``: a deterministic policy inside the action box."""

    # registered buffers (nn.Module's attribute lookup types them as Tensor | Module)
    scale: torch.Tensor
    bias: torch.Tensor

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int], low: np.ndarray, high: np.ndarray):
        super().__init__()
        self.net = mlp([obs_dim, *hidden, act_dim])
        self.register_buffer("scale", torch.as_tensor((high - low) / 2.0, dtype=torch.float32))
        self.register_buffer("bias", torch.as_tensor((high + low) / 2.0, dtype=torch.float32))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.bias + self.scale * torch.tanh(self.net(obs))

    def forward_with_preactivation(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The action and the MLP's output before the tanh (for the action-magnitude penalty)."""
        pre = self.net(obs)
        return self.bias + self.scale * torch.tanh(pre), pre


class Critic(nn.Module):
    """``Q(s, a)``: an MLP over the concatenated state and continuous action."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int]):
        super().__init__()
        self.net = mlp([obs_dim + act_dim, *hidden, 1])

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        q: torch.Tensor = self.net(torch.cat([obs, action], dim=-1)).squeeze(-1)
        return q


def box_action(action: np.ndarray, noise: np.ndarray | None, low: np.ndarray, high: np.ndarray,
               query_masked: bool) -> np.ndarray:
    """A learner's action vector as the env gets it: plus ``noise`` in units of the half-range,
    clipped to the box, and with ``query_masked`` the query held at its low bound (the env then
    executes the argmax of the first three, ``env.mask_query``)."""
    if noise is not None:
        action = action + noise.astype(np.float32) * (high - low) / 2.0
    clipped: np.ndarray = np.clip(action, low, high).astype(np.float32)
    if query_masked:
        clipped[QUERY] = low[QUERY]
    return clipped


def polyak(target: nn.Module, source: nn.Module, tau: float) -> None:
    """``θ' ← τ θ + (1 − τ) θ'``."""
    with torch.no_grad():
        for t, s in zip(target.parameters(), source.parameters()):
            t.mul_(1.0 - tau).add_(s, alpha=tau)


def resolve_device(device: str) -> str:
    """``agent.device`` as a torch device: ``auto`` is cuda when available, else cpu.

    ``cuda`` on a machine where ``torch.cuda.is_available()`` is false is a :class:`SemxError`
    naming ``agent.device``, raised before any tensor is placed there."""
    from semx.errors import SemxError

    name = str(device)
    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda") and not torch.cuda.is_available():
        why = "torch was built without CUDA" if torch.version.cuda is None else "no CUDA GPU is visible"
        raise SemxError(f"agent.device: {name!r} is not available here ({why}); use cpu or auto")
    return name


class DDPG:
    """Actor, critic, their targets and optimisers. Build with :meth:`from_spaces`."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        low: np.ndarray,
        high: np.ndarray,
        *,
        actor_hidden: Sequence[int] = (256, 256),
        critic_hidden: Sequence[int] = (256, 256),
        actor_lr: float = 1e-4,
        critic_lr: float = 1e-3,
        gamma: float = 0.99,
        tau: float = 0.005,
        action_l2: float = 0.0,
        critic_action: str = "continuous",
        actor_gradient: str = "straight_through",
        device: str | torch.device = "cpu",
    ):
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.low = np.asarray(low, dtype=np.float32).reshape(act_dim)
        self.high = np.asarray(high, dtype=np.float32).reshape(act_dim)
        self.gamma, self.tau = float(gamma), float(tau)
        self.action_l2 = float(action_l2)
        if critic_action not in CRITIC_ACTIONS:
            raise ValueError(f"critic_action must be one of {', '.join(CRITIC_ACTIONS)}, not {critic_action!r}")
        self.critic_action = critic_action
        if actor_gradient not in ACTOR_GRADIENTS:
            raise ValueError(f"actor_gradient must be one of {', '.join(ACTOR_GRADIENTS)}, not {actor_gradient!r}")
        if actor_gradient == "all_actions" and critic_action != "onehot":
            raise ValueError("actor_gradient 'all_actions' needs critic_action 'onehot'")
        self.actor_gradient = actor_gradient
        self.device = torch.device(device)
        self.actor = Actor(obs_dim, act_dim, actor_hidden, self.low, self.high).to(self.device)
        self.critic = Critic(obs_dim, act_dim, critic_hidden).to(self.device)
        self.actor_target = Actor(obs_dim, act_dim, actor_hidden, self.low, self.high).to(self.device)
        self.critic_target = Critic(obs_dim, act_dim, critic_hidden).to(self.device)
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=actor_lr)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=critic_lr)
        self.updates = 0
        #: set by the trainer per phase (``env.mask_query``): the env does not execute a query,
        #: so acting, the critic's target and the actor's objective leave it out
        self.query_masked = False

    @classmethod
    def from_spaces(cls, observation_space: Any, action_space: Any, agent: Any, device: str | None = None) -> DDPG:
        """Build for a gymnasium Box observation and Box action space from an ``AgentSpec``."""
        for what, space in (("observation", observation_space), ("action", action_space)):
            if type(space).__name__ != "Box":
                raise TypeError(f"DDPG needs a Box {what} space, got {space}")
        if len(action_space.shape) != 1:
            raise TypeError(f"DDPG needs a 1-D action space, got shape {action_space.shape}")
        dev = resolve_device(device or agent.device)
        return cls(
            int(np.prod(observation_space.shape)),
            int(action_space.shape[0]),
            action_space.low,
            action_space.high,
            actor_hidden=agent.actor_hidden,
            critic_hidden=agent.critic_hidden,
            actor_lr=agent.actor_lr,
            critic_lr=agent.critic_lr,
            gamma=agent.gamma,
            tau=agent.tau,
            action_l2=getattr(agent, "action_l2", 0.0),
            critic_action=getattr(agent, "critic_action", "continuous"),
            actor_gradient=getattr(agent, "actor_gradient", "straight_through"),
            device=dev,
        )

    # -- acting ---------------------------------------------------------------------------

    @torch.no_grad()
    def act(self, obs: np.ndarray, noise: np.ndarray | None = None) -> np.ndarray:
        """The actor's action for one observation, plus ``noise`` in units of the half-range."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(1, -1), device=self.device)
        return box_action(self.actor(x)[0].cpu().numpy(), noise, self.low, self.high, self.query_masked)

    def networks(self) -> tuple[nn.Module, ...]:
        """The trained networks (their targets aside): what a run counts and evaluation puts in eval mode."""
        return self.actor, self.critic

    def _masked(self, action: torch.Tensor) -> torch.Tensor:
        """A batch of actor outputs as the env executes them while the query is masked: the
        query's value at its low bound, so neither the critic's target nor the actor's objective
        counts on a query the env would not run."""
        if not self.query_masked:
            return action
        low = torch.full_like(action[..., QUERY:QUERY + 1], float(self.low[QUERY]))
        return torch.cat([action[..., :QUERY], low, action[..., QUERY + 1:]], dim=-1)

    # -- learning -------------------------------------------------------------------------

    def update(self, batch: Batch) -> dict[str, float]:
        """One DDPG step on a minibatch; returns the losses.

        Critic: minimise ``(r + γ(1−d) Q'(s', μ'(s')) − Q(s, a))²`` (eq. 5, with ``d`` = 1 only
        for a true terminal state; a time-limit truncation bootstraps). An n-step batch brings its
        own ``r`` (the discounted sum) and factor ``γ^m`` in place of ``γ``. Actor: maximise
        ``Q(s, μ(s))`` minus ``action_l2 · mean(u²)``, ``u`` the actor's output before the tanh.
        Targets: Polyak averaging with τ.

        The penalty keeps the tanh out of saturation. Without it, wherever the critic's ``Q``
        still rises towards the box edge the actor's pre-activations keep growing (Adam rescales
        the vanishing gradient of a saturated tanh into full-size steps), the gradient through
        the tanh dies, and the actor can no longer follow the critic.
        """
        with torch.no_grad():
            next_q = self.critic_target(batch.next_obs,
                                        self._critic_input(self._masked(self.actor_target(batch.next_obs))))
            discount = self.gamma if batch.discounts is None else batch.discounts
            target = batch.rewards + discount * (1.0 - batch.dones) * next_q
        q = self.critic(batch.obs, self._critic_input(batch.actions))
        critic_loss = F.mse_loss(q, target)
        self.critic_opt.zero_grad()
        critic_loss.backward()  # type: ignore[no-untyped-call]  # torch leaves Tensor.backward unannotated
        _guard_finite("critic", critic_loss, self.critic)  # before the step: nothing has changed yet
        self.critic_opt.step()

        action, pre = self.actor.forward_with_preactivation(batch.obs)
        actor_loss = -self._actor_q(batch.obs, self._masked(action)).mean()
        if self.action_l2 > 0.0:
            actor_loss = actor_loss + self.action_l2 * pre.pow(2).mean()
        self.actor_opt.zero_grad()
        actor_loss.backward()  # type: ignore[no-untyped-call]  # torch leaves Tensor.backward unannotated
        _guard_finite("actor", actor_loss, self.actor)
        self.actor_opt.step()

        polyak(self.actor_target, self.actor, self.tau)
        polyak(self.critic_target, self.critic, self.tau)
        self.updates += 1
        return {
            "critic": float(critic_loss.item()),
            "actor": float(actor_loss.item()),
            "q_mean": float(q.mean().item()),
            "preact_abs": float(pre.detach().abs().mean().item()),
        }

    def _actor_q(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """What the actor maximises.

        ``continuous``: ``Q(s, μ(s))``. ``onehot`` with ``actor_gradient: straight_through``: the
        Q of the argmax, its gradient through a softmax of ``μ(s)``. ``all_actions``: the expected
        Q under that softmax, ``Σ_k softmax(μ(s)/T)_k · Q(s, e_k)``, with the four Q values of the
        critic held fixed; its gradient moves probability, and so the argmax, towards the action
        the critic rates best, where a straight-through gradient only sees the critic's slope at
        the one action taken.
        """
        if self.actor_gradient == "all_actions":
            with torch.no_grad():
                eye = torch.eye(self.act_dim, device=obs.device, dtype=obs.dtype)
                q_all = torch.stack([self.critic(obs, eye[k].expand(len(obs), -1)) for k in range(self.act_dim)], -1)
            return (torch.softmax(action / ONEHOT_TEMPERATURE, dim=-1) * q_all).sum(-1)
        q: torch.Tensor = self.critic(obs, self._critic_input(action, straight_through=True))
        return q

    def _critic_input(self, action: torch.Tensor, straight_through: bool = False) -> torch.Tensor:
        """What the critic sees of an action vector.

        ``continuous`` (the paper's DDPG): the vector itself. ``onehot``: the one-hot of its
        argmax, i.e. the discrete action the env executes, so the critic learns Q(s, k) of the
        four actions instead of a function that is flat between argmax boundaries. The actor's
        gradient then flows through a softmax of the vector (straight-through, as in
        Gumbel-softmax DDPG for discrete actions): forward one-hot, backward softmax.
        """
        if self.critic_action == "continuous":
            return action
        hard = F.one_hot(action.argmax(dim=-1), self.act_dim).to(action.dtype)
        if not straight_through:
            return hard
        soft = torch.softmax(action / ONEHOT_TEMPERATURE, dim=-1)
        return hard + soft - soft.detach()

    # -- checkpointing --------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "updates": self.updates,
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
        }

    def load_state_dict(self, state: dict[str, Any], *, networks_only: bool = False) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_target.load_state_dict(state.get("actor_target", state["actor"]))
        self.critic_target.load_state_dict(state.get("critic_target", state["critic"]))
        if not networks_only and "actor_opt" in state:
            self.actor_opt.load_state_dict(state["actor_opt"])
            self.critic_opt.load_state_dict(state["critic_opt"])
        self.updates = int(state.get("updates", 0))
