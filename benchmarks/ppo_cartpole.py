"""semx's PPO adapter against stable-baselines3's own PPO.learn() on gymnasium's CartPole-v1.

``agent.algo: ppo`` keeps semx's loop (:class:`~semx.training.collectors.Collector` and
:class:`~semx.training.learner.OnPolicyLearner`) and takes SB3's policy, rollout buffer, GAE and
``PPO.train()`` (semx/agent/ppo.py). This benchmark checks that the adapter learns as SB3 does:
both train with ``agent.ppo``'s defaults (n_steps 1024, batch 64, 10 epochs, lr 3e-4, GAE λ 0.95,
clip 0.2, entropy 0.01, [64, 64] nets, γ 0.99) for the same steps per seed, and each final policy
is evaluated greedily on 10 episodes with fixed seeds. CartPole's two actions reach semx's loop as
a Box(2) whose argmax is the action, as semx's env executes a 4-vector's.

    nice -n 10 python benchmarks/ppo_cartpole.py               # seeds 0-2, 30 000 steps each
    python benchmarks/ppo_cartpole.py --steps 5000 --seeds 0     # a quick look
"""

from __future__ import annotations

import time
from typing import Any

import gymnasium as gym
import numpy as np
from sb3_compare import compare, evaluate

from semx.agent import GaussianNoise, LinearSchedule, ReplayBuffer
from semx.agent.ppo import PPOAgent
from semx.seeding import generator, seed_everything
from semx.spec import AgentSpec
from semx.training.collectors import Collector
from semx.training.learner import OnPolicyLearner

GAMMA = 0.99


class ArgmaxAction(gym.ActionWrapper):  # type: ignore[type-arg]
    """A discrete env behind a Box action whose argmax is the action (semx's action interface)."""

    def __init__(self, env: gym.Env):  # type: ignore[type-arg]
        super().__init__(env)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (int(env.action_space.n),), dtype=np.float32)

    def action(self, action: Any) -> int:
        return int(np.argmax(action))


def run_semx(seed: int, steps: int) -> tuple[tuple[float, float], float]:
    seed_everything(seed)
    env = ArgmaxAction(gym.make("CartPole-v1"))
    agent = PPOAgent(env.observation_space, env.action_space, AgentSpec(algo="ppo", gamma=GAMMA), device="cpu")
    agent.seed_sampling(generator(seed, "policy-sampling"))
    buffer = ReplayBuffer(256, env.observation_space.shape, 2, rng=generator(seed, "buffer"))
    noise = GaussianNoise(2, LinearSchedule(0.0, 0.0, 0), generator(seed, "noise"))  # not read by PPO
    collector = Collector(env, agent, buffer, noise, seed=seed)
    learner = OnPolicyLearner(agent, buffer)
    t0 = time.perf_counter()
    for step in range(steps):
        collector.step(step)
        learner.after_env_step(step + 1)
    rate = steps / (time.perf_counter() - t0)
    return evaluate("CartPole-v1", lambda o: int(np.argmax(agent.act(o)))), rate


def run_sb3(seed: int, steps: int) -> tuple[tuple[float, float], float]:
    from stable_baselines3 import PPO

    p = AgentSpec(algo="ppo").ppo
    model = PPO("MlpPolicy", gym.make("CartPole-v1"), n_steps=p.n_steps, batch_size=p.batch_size, n_epochs=p.n_epochs,
                learning_rate=p.lr, gamma=GAMMA, gae_lambda=p.gae_lambda, clip_range=p.clip_range,
                ent_coef=p.ent_coef, vf_coef=p.vf_coef, max_grad_norm=p.max_grad_norm,
                policy_kwargs={"net_arch": list(p.hidden)}, seed=seed, device="cpu", verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    rate = steps / (time.perf_counter() - t0)
    return evaluate("CartPole-v1", lambda o: int(model.predict(o, deterministic=True)[0])), rate


def main() -> None:
    compare(__doc__.splitlines()[0], "CartPole-v1", run_semx, run_sb3, default_steps=30_000)


if __name__ == "__main__":
    main()
