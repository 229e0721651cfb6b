"""What the semx-against-stable-baselines3 benchmarks share (``ddpg_pendulum.py``,
``ppo_cartpole.py``): the fixed-seed greedy evaluation and the side-by-side run over seeds."""

from __future__ import annotations

import argparse
from typing import Any, Callable

import gymnasium as gym
import numpy as np
import torch

#: a trainer for one seed and step budget: ((mean eval return, its sd over episodes), steps/s)
Run = Callable[[int, int], tuple[tuple[float, float], float]]


def evaluate(env_id: str, policy: Callable[[np.ndarray], Any], episodes: int = 10) -> tuple[float, float]:
    """Mean and sd of the return of ``policy`` over ``episodes`` episodes seeded 10 000, 10 001, …"""
    env = gym.make(env_id)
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


def compare(description: str, env_id: str, run_semx: Run, run_sb3: Run, default_steps: int) -> None:
    """Parse ``--steps --seeds --threads``, run semx then SB3 for each seed, print both."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--steps", type=int, default=default_steps, help="env steps per seed")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="training seeds")
    parser.add_argument("--threads", type=int, default=1, help="torch threads for both")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rows = []
    for seed in args.seeds:
        s_ret, s_rate = run_semx(seed, args.steps)
        b_ret, b_rate = run_sb3(seed, args.steps)
        rows.append((seed, s_ret[0], s_rate, b_ret[0], b_rate))
        print(f"seed {seed}: semx {s_ret[0]:8.1f} ± {s_ret[1]:5.1f} ({s_rate:6.1f} steps/s) | "
              f"sb3 {b_ret[0]:8.1f} ± {b_ret[1]:5.1f} ({b_rate:6.1f} steps/s)   (± over 10 eval episodes)", flush=True)
    arr = np.array(rows)
    print(f"\n{env_id}, {args.steps} steps, seeds {args.seeds}, torch threads {args.threads}")
    print(f"{'':8}{'mean eval return (± sd over seeds)':>36}{'steps/s':>10}")
    print(f"{'semx':8}{arr[:, 1].mean():>28.1f} ± {arr[:, 1].std():<6.1f}{arr[:, 2].mean():>10.1f}")
    print(f"{'sb3':8}{arr[:, 3].mean():>28.1f} ± {arr[:, 3].std():<6.1f}{arr[:, 4].mean():>10.1f}")
