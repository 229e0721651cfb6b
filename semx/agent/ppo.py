"""Stable-baselines3's PPO and sb3-contrib's MaskablePPO, driven by semx's curriculum loop.

SB3's ``learn()`` owns its env loop; semx's trainer owns its own (phases, re-weighted rewards,
checkpoints, ``--resume``, val evaluation, env workers, signals). This adapter keeps semx's loop
and takes from SB3 everything that makes PPO what it is: the actor-critic policy
(``ActorCriticPolicy``, or ``MaskableActorCriticPolicy``), the rollout buffer and its GAE
(``RolloutBuffer.compute_returns_and_advantage``), and the update itself (``PPO.train()``, the
clipped surrogate, value and entropy losses). The algorithm object is built on a spaces-only env
that is never stepped.

* :meth:`PPOAgent.act` speaks semx's action interface: +1 at the chosen action, -1 elsewhere (the
  env executes the argmax). With ``noise`` (training) it samples from the policy with its own
  seeded generator; without (greedy evaluation) it takes the most probable action;
  :meth:`PPOAgent.sample` draws with a caller's generator (``eval.acting: sampled``).
* :meth:`PPOAgent.observe` adds the step the env executed to the rollout, with the value and
  log-probability of the executed action under the policy that chose it (the policy changes
  only in :meth:`train_rollout`). A time-limit truncation bootstraps as SB3 does (``r + γ V(s')``).
  When ``agent.ppo.n_steps`` steps are in, :meth:`train_rollout` runs ``PPO.train()``.
* A phase change ends the rollout early (:meth:`end_rollout`): its steps are trained on, so no
  update mixes two phases' rewards.
* With ``maskable-ppo`` the query is masked in phases that mask it (``env.mask_query``); the
  rollout keeps each step's mask for the update, as MaskablePPO's own loop does.

Needs stable-baselines3, which semx installs, and sb3-contrib for ``maskable-ppo``:
``pip install 'semx[sb3]'``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from semx.agent.ddpg import QUERY, resolve_device

#: agent.algo → (module, class) of the SB3 algorithm it runs
ALGOS = {"ppo": ("stable_baselines3", "PPO"), "maskable-ppo": ("sb3_contrib", "MaskablePPO")}


def _import(algo: str) -> Any:
    import importlib

    from semx.errors import SemxError

    module, name = ALGOS[algo]
    try:
        return getattr(importlib.import_module(module), name)
    except ImportError:
        package = module.replace("_", "-")
        fix = "pip install 'semx[sb3]'" if package == "sb3-contrib" else f"pip install {package} (semx needs it)"
        raise SemxError(f"agent.algo {algo!r} needs {package}, which is not installed: {fix}") from None


def _spaces_env(observation_space: Any, n_actions: int) -> Any:
    """A VecEnv that only carries the spaces SB3 builds its networks from; never stepped."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    class _Spaces(gym.Env):
        def __init__(self) -> None:
            self.observation_space = gym.spaces.Box(observation_space.low, observation_space.high,
                                                    dtype=np.float32)
            self.action_space = gym.spaces.Discrete(n_actions)

        def step(self, action: Any) -> Any:
            raise RuntimeError("the spaces-only env of semx.agent.ppo is never stepped")

        def reset(self, *, seed: int | None = None, options: Any = None) -> Any:
            return self.observation_space.sample(), {}

    return DummyVecEnv([_Spaces])


class PPOAgent:
    """An SB3 PPO (or MaskablePPO) model, acting and learning through semx's loop."""

    def __init__(self, observation_space: Any, action_space: Any, agent: Any, device: str | None = None):
        cls = _import(str(agent.algo))  # first: a missing library is one clear error
        from stable_baselines3.common.logger import configure

        self.algo = str(agent.algo)
        self.maskable = self.algo == "maskable-ppo"
        self.low = np.asarray(action_space.low, dtype=np.float32)
        self.high = np.asarray(action_space.high, dtype=np.float32)
        self.n_actions = int(action_space.shape[0])
        self.obs_dim = int(np.prod(observation_space.shape))
        self.gamma = float(agent.gamma)
        p = agent.ppo
        self.model = cls(
            "MlpPolicy", _spaces_env(observation_space, self.n_actions), n_steps=p.n_steps, batch_size=p.batch_size,
            n_epochs=p.n_epochs, learning_rate=p.lr, gamma=self.gamma, gae_lambda=p.gae_lambda,
            clip_range=p.clip_range, ent_coef=p.ent_coef, vf_coef=p.vf_coef, max_grad_norm=p.max_grad_norm,
            policy_kwargs={"net_arch": list(p.hidden)}, device=resolve_device(device or agent.device), seed=None,
            verbose=0)
        self.model.set_logger(configure(None, []))  # PPO.train() records its losses there; nothing is written
        self.model._current_progress_remaining = 1.0  # constant lr and clip range (SB3's defaults)
        self.device = self.model.device
        self.rng = np.random.default_rng(0)  # reseeded by the trainer (seed_sampling)
        self.rollouts = 0
        #: set by the trainer per phase (``env.mask_query``): the env does not execute a query
        self.query_masked = False
        self._episode_start = True
        #: ``agent.imitation`` (semx.training.imitation): whether it has run, and the value-only
        #: rollouts still owed after it
        self.imitation = getattr(agent, "imitation", None)
        self.imitated = False
        self.warmup_rollouts = 0

    @property
    def policy(self) -> Any:
        return self.model.policy

    def networks(self) -> tuple[torch.nn.Module, ...]:
        """The trained network: what a run counts and evaluation puts in eval mode."""
        return (self.model.policy,)

    def seed_sampling(self, rng: np.random.Generator) -> None:
        """The generator training draws its actions from (checkpointed with the agent)."""
        self.rng = rng

    # -- acting ---------------------------------------------------------------------------

    def masks(self) -> np.ndarray:
        """The allowed actions now (MaskablePPO's ``action_masks``): the query is out when masked."""
        allowed = np.ones(self.n_actions, dtype=bool)
        if self.query_masked:
            allowed[QUERY] = False
        return allowed

    def _distribution(self, obs: Any) -> Any:
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(-1, self.obs_dim), device=self.device)
        if self.maskable:
            return self.policy.get_distribution(x, action_masks=self.masks()[None])
        return self.policy.get_distribution(x)

    @torch.no_grad()
    def probabilities(self, obs: np.ndarray) -> np.ndarray:
        """The policy's action probabilities for one observation."""
        probs: np.ndarray = self._distribution(obs).distribution.probs[0].cpu().numpy().astype(np.float64)
        return probs

    def action_vector(self, index: int) -> np.ndarray:
        """The action vector the env executes as action ``index``: +1 there, -1 elsewhere."""
        action: np.ndarray = self.low.copy()
        action[index] = self.high[index]
        return action

    def act(self, obs: np.ndarray, noise: np.ndarray | None = None) -> np.ndarray:
        """The action vector: sampled from the policy while training (``noise`` given; its values
        are not read), else the most probable action."""
        if noise is None:
            return self.action_vector(int(np.argmax(self.probabilities(obs))))
        return self.sample(obs, self.rng)

    def sample(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """An action vector drawn from the policy with ``rng``."""
        probs = self.probabilities(obs)
        return self.action_vector(int(rng.choice(self.n_actions, p=probs / probs.sum())))

    # -- learning -------------------------------------------------------------------------

    def actor_parameters(self) -> list[torch.nn.Parameter]:
        """The parameters of the action distribution (SB3's policy MLP and action head; the value
        MLP and head are separate nets in ``MlpPolicy``)."""
        return [*self.policy.mlp_extractor.policy_net.parameters(), *self.policy.action_net.parameters()]

    def fit_labels(self, obs: np.ndarray, labels: np.ndarray, *, epochs: int, batch_size: int, lr: float,
                   rng: np.random.Generator) -> dict[str, float]:
        """Fit the action distribution to ``labels`` (action indices) at ``obs`` by cross-entropy, with
        an Adam of its own over :meth:`actor_parameters` (PPO's optimiser is left as it was). Returns
        the last epoch's mean loss and the share of labels the most probable action then matches."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(len(labels), self.obs_dim), device=self.device)
        y = torch.as_tensor(np.asarray(labels, dtype=np.int64), device=self.device)
        masks = np.tile(self.masks(), (len(labels), 1)) if self.maskable else None
        params = self.actor_parameters()
        optimiser = torch.optim.Adam(params, lr=lr)
        self.policy.set_training_mode(True)
        for _ in range(int(epochs)):
            order = torch.as_tensor(rng.permutation(len(labels)), device=self.device)
            loss_sum = 0.0
            for start in range(0, len(labels), int(batch_size)):
                idx = order[start:start + int(batch_size)]
                kwargs = {"action_masks": masks[idx.cpu().numpy()]} if masks is not None else {}
                _, log_prob, _ = self.policy.evaluate_actions(x[idx], y[idx], **kwargs)
                loss = -log_prob.mean()
                optimiser.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(params, self.model.max_grad_norm)
                optimiser.step()
                loss_sum += float(loss.item()) * len(idx)
        self.policy.set_training_mode(False)
        with torch.no_grad():
            kwargs = {"action_masks": masks} if masks is not None else {}
            probs = self.policy.get_distribution(x, **kwargs).distribution.probs
            accuracy = float((probs.argmax(dim=1) == y).float().mean().item())
        return {"loss": loss_sum / max(len(labels), 1), "accuracy": accuracy}

    @torch.no_grad()
    def _value(self, obs: np.ndarray) -> torch.Tensor:
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(1, -1), device=self.device)
        value: torch.Tensor = self.policy.predict_values(x)
        return value

    def observe(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray,
                terminated: bool, ended: bool) -> dict[str, float] | None:
        """Add one executed step to the rollout (``ended``: its episode ends here, by termination,
        the time limit or a cut); train when the rollout is full and return its losses."""
        index = int(np.argmax(action))
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(1, -1), device=self.device)
        act = torch.as_tensor([index], device=self.device)
        kwargs = {"action_masks": self.masks()[None]} if self.maskable else {}
        with torch.no_grad():
            value, log_prob, _ = self.policy.evaluate_actions(x, act, **kwargs)
        if ended and not terminated:
            reward += self.gamma * float(self._value(next_obs).item())  # SB3's bootstrap at a truncation
        self.model.rollout_buffer.add(np.asarray(obs, dtype=np.float32).reshape(1, -1), np.array([[index]]),
                                      np.array([reward], dtype=np.float32), np.array([self._episode_start]),
                                      value, log_prob, **kwargs)
        self._episode_start = bool(ended)
        self._last = (np.asarray(next_obs, dtype=np.float32), bool(terminated or ended))
        if self.model.rollout_buffer.full:
            return self.train_rollout()
        return None

    def end_rollout(self) -> dict[str, float] | None:
        """Train on the steps collected so far (a phase change); the next step starts an episode."""
        pos = int(self.model.rollout_buffer.pos)
        self._episode_start = True
        if pos == 0:
            return None
        buf = self.model.rollout_buffer
        full = type(buf)(pos, buf.observation_space, buf.action_space, device=buf.device,
                         gae_lambda=buf.gae_lambda, gamma=buf.gamma, n_envs=1)
        for name in ("observations", "actions", "rewards", "episode_starts", "values", "log_probs",
                     *(("action_masks",) if self.maskable else ())):
            getattr(full, name)[:] = getattr(buf, name)[:pos]
        full.pos, full.full = pos, True
        self.model.rollout_buffer = full
        try:
            return self.train_rollout()
        finally:
            buf.reset()
            self.model.rollout_buffer = buf

    def train_rollout(self) -> dict[str, float]:
        """GAE over the rollout (bootstrapped from the last next observation), then ``PPO.train()``."""
        buf = self.model.rollout_buffer
        next_obs, done = self._last
        buf.compute_returns_and_advantage(last_values=self._value(next_obs), dones=np.array([done]))
        frozen = self.actor_parameters() if self.warmup_rollouts > 0 else []
        for p in frozen:  # a value warm-up: only the value net trains (the policy acts as cloned)
            p.requires_grad_(False)
        try:
            self.model.train()
        finally:
            for p in frozen:
                p.requires_grad_(True)
        if frozen:
            self.warmup_rollouts -= 1
        self.rollouts += 1
        buf.reset()
        values = self.model.logger.name_to_value
        out = {"actor": float(values["train/policy_gradient_loss"]), "critic": float(values["train/value_loss"]),
               "entropy": float(-values["train/entropy_loss"]), "approx_kl": float(values["train/approx_kl"])}
        self.model.logger.dump(0)  # clears the recorded values (the null logger writes nothing)
        return out

    # -- checkpointing --------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        buf = self.model.rollout_buffer
        rollout = {name: torch.as_tensor(getattr(buf, name)[:buf.pos].copy())
                   for name in ("observations", "actions", "rewards", "episode_starts", "values", "log_probs",
                                *(("action_masks",) if self.maskable else ()))}
        last = getattr(self, "_last", None)
        extra = {} if self.imitation is None else {"imitation": {"done": self.imitated, "warmup": self.warmup_rollouts}}
        return {**extra, "algo": self.algo, "policy": self.policy.state_dict(), "opt": self.policy.optimizer.state_dict(),
                "n_updates": int(self.model._n_updates), "rollouts": self.rollouts, "rng": self.rng.bit_generator.state,
                "rollout": rollout, "episode_start": self._episode_start, "obs_dim": self.obs_dim,
                "last": None if last is None else (torch.as_tensor(last[0]), last[1])}

    def load_state_dict(self, state: dict[str, Any], *, networks_only: bool = False) -> None:
        if state.get("algo") != self.algo:
            held = state.get("algo") or ("a DDPG actor and critic" if "actor" in state else "another agent")
            raise KeyError(f"the checkpoint holds no {self.algo} policy (agent.algo differs: it holds {held})")
        self.policy.load_state_dict(state["policy"])
        if networks_only:
            return
        self.policy.optimizer.load_state_dict(state["opt"])
        self.model._n_updates = int(state["n_updates"])
        self.rollouts = int(state["rollouts"])
        self.rng.bit_generator.state = state["rng"]
        buf = self.model.rollout_buffer
        buf.reset()
        for name, value in state["rollout"].items():
            getattr(buf, name)[:len(value)] = value.numpy()
        buf.pos = len(state["rollout"]["rewards"])
        self._episode_start = True  # a resumed run starts a new episode (semx.training.collectors)
        if "imitation" in state:
            self.imitated = bool(state["imitation"]["done"])
            self.warmup_rollouts = int(state["imitation"]["warmup"])
        if state.get("last") is not None:
            self._last = (state["last"][0].numpy(), bool(state["last"][1]))
