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

import argparse
import time
from typing import Any, Callable

import gymnasium as gym
import numpy as np
import torch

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


def evaluate(policy: Callable[[np.ndarray], int], episodes: int = 10) -> tuple[float, float]:
    env = gym.make("CartPole-v1")
    returns = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=10_000 + ep)
        done, total = False, 0.0
        while not done:
            obs, reward, terminated, truncated, _ = env.step(policy(obs))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns)), float(np.std(returns))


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
    return evaluate(lambda o: int(np.argmax(agent.act(o)))), rate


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
    return evaluate(lambda o: int(model.predict(o, deterministic=True)[0])), rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=30_000, help="env steps per seed")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="training seeds")
    parser.add_argument("--threads", type=int, default=1, help="torch threads for both")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rows = []
    for seed in args.seeds:
        s_ret, s_rate = run_semx(seed, args.steps)
        b_ret, b_rate = run_sb3(seed, args.steps)
        rows.append((seed, s_ret[0], s_rate, b_ret[0], b_rate))
        print(f"seed {seed}: semx {s_ret[0]:6.1f} ± {s_ret[1]:5.1f} ({s_rate:6.1f} steps/s) | "
              f"sb3 {b_ret[0]:6.1f} ± {b_ret[1]:5.1f} ({b_rate:6.1f} steps/s)   (± over 10 eval episodes)", flush=True)
    arr = np.array(rows)
    print(f"\nCartPole-v1, {args.steps} steps, seeds {args.seeds}, torch threads {args.threads}")
    print(f"{'':8}{'mean eval return (± sd over seeds)':>36}{'steps/s':>10}")
    print(f"{'semx':8}{arr[:, 1].mean():>28.1f} ± {arr[:, 1].std():<6.1f}{arr[:, 2].mean():>10.1f}")
    print(f"{'sb3':8}{arr[:, 3].mean():>28.1f} ± {arr[:, 3].std():<6.1f}{arr[:, 4].mean():>10.1f}")


if __name__ == "__main__":
    main()
