"""semx's DDPG against stable-baselines3's DDPG on gymnasium's Pendulum-v1, same budget.

Both use SB3 2.x's DDPG defaults: actor and critic [400, 300], Adam lr 1e-3, batch 256,
γ = 0.99, τ = 0.005, 100 random steps first, one update per env step, Gaussian noise σ = 0.1
(in units of the action half-range). Each trains 12 000 steps per seed (seeds 0–2) and is then
evaluated deterministically on 10 episodes with fixed seeds.

    nice -n 10 python benchmarks/ddpg_pendulum.py            # full run (tens of minutes on 2 cores)
    python benchmarks/ddpg_pendulum.py --steps 2000 --seeds 0  # a quick look
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch

from semx.agent import DDPG, GaussianNoise, LinearSchedule, ReplayBuffer
from semx.seeding import generator, seed_everything
from semx.spec import AgentSpec
from semx.training.collectors import Collector
from semx.training.learner import Learner

HIDDEN = [400, 300]
LR, BATCH, GAMMA, TAU, STARTS, SIGMA = 1e-3, 256, 0.99, 0.005, 100, 0.1


def evaluate(policy, episodes: int = 10) -> tuple[float, float]:
    env = gym.make("Pendulum-v1")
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
    env = gym.make("Pendulum-v1")
    spec = AgentSpec(actor_hidden=HIDDEN, critic_hidden=HIDDEN, actor_lr=LR, critic_lr=LR, gamma=GAMMA, tau=TAU)
    agent = DDPG.from_spaces(env.observation_space, env.action_space, spec)
    buffer = ReplayBuffer(steps, env.observation_space.shape, 1, rng=generator(seed, "buffer"))
    noise = GaussianNoise(1, LinearSchedule(SIGMA, SIGMA, 0), generator(seed, "noise"))
    collector = Collector(env, agent, buffer, noise, seed=seed, learning_starts=STARTS)
    learner = Learner(agent, buffer, batch_size=BATCH, learning_starts=STARTS)
    t0 = time.perf_counter()
    for step in range(steps):
        collector.step(step)
        learner.after_env_step(step + 1)
    rate = steps / (time.perf_counter() - t0)
    return evaluate(agent.act), rate


def run_sb3(seed: int, steps: int) -> tuple[tuple[float, float], float]:
    from stable_baselines3 import DDPG as SB3DDPG
    from stable_baselines3.common.noise import NormalActionNoise

    env = gym.make("Pendulum-v1")
    noise = NormalActionNoise(mean=np.zeros(1), sigma=SIGMA * np.ones(1))  # added to the [-1, 1]-scaled action
    model = SB3DDPG("MlpPolicy", env, action_noise=noise, seed=seed, verbose=0, device="cpu",
                    learning_starts=STARTS, batch_size=BATCH, learning_rate=LR, gamma=GAMMA, tau=TAU,
                    policy_kwargs={"net_arch": HIDDEN})
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    rate = steps / (time.perf_counter() - t0)
    return evaluate(lambda o: model.predict(o, deterministic=True)[0]), rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=12_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--threads", type=int, default=1, help="torch threads for both")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rows = []
    for seed in args.seeds:
        s_ret, s_rate = run_semx(seed, args.steps)
        b_ret, b_rate = run_sb3(seed, args.steps)
        rows.append((seed, s_ret[0], s_rate, b_ret[0], b_rate))
        print(f"seed {seed}: semx {s_ret[0]:8.1f} ± {s_ret[1]:5.1f} ({s_rate:5.1f} steps/s) | "
              f"sb3 {b_ret[0]:8.1f} ± {b_ret[1]:5.1f} ({b_rate:5.1f} steps/s)   (± over 10 eval episodes)", flush=True)
    arr = np.array(rows)
    print(f"\nPendulum-v1, {args.steps} steps, seeds {args.seeds}, torch threads {args.threads}")
    print(f"{'':8}{'mean eval return (± over seeds)':>32}{'steps/s':>10}")
    print(f"{'semx':8}{arr[:, 1].mean():>24.1f} ± {arr[:, 1].std():<6.1f}{arr[:, 2].mean():>10.1f}")
    print(f"{'sb3':8}{arr[:, 3].mean():>24.1f} ± {arr[:, 3].std():<6.1f}{arr[:, 4].mean():>10.1f}")


if __name__ == "__main__":
    main()
