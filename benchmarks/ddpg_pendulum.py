"""semx's DDPG against stable-baselines3's DDPG on gymnasium's Pendulum-v1, same budget.

Both use SB3 2.x's DDPG defaults: actor and critic [400, 300], Adam lr 1e-3, batch 256,
γ = 0.99, τ = 0.005, 100 random steps first, one update per env step, Gaussian noise σ = 0.1
(in units of the action half-range). Each trains 12 000 steps per seed (seeds 0–2) and is then
evaluated deterministically on 10 episodes with fixed seeds.

    nice -n 10 python benchmarks/ddpg_pendulum.py            # full run (tens of minutes on 2 cores)
    python benchmarks/ddpg_pendulum.py --steps 2000 --seeds 0  # a quick look
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
from sb3_compare import compare, evaluate

from semx.agent import DDPG, GaussianNoise, LinearSchedule, ReplayBuffer
from semx.seeding import generator, seed_everything
from semx.spec import AgentSpec
from semx.training.collectors import Collector
from semx.training.learner import Learner

HIDDEN = [400, 300]
LR, BATCH, GAMMA, TAU, STARTS, SIGMA = 1e-3, 256, 0.99, 0.005, 100, 0.1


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
    return evaluate("Pendulum-v1", agent.act), rate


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
    return evaluate("Pendulum-v1", lambda o: model.predict(o, deterministic=True)[0]), rate


def main() -> None:
    compare(__doc__.splitlines()[0], "Pendulum-v1", run_semx, run_sb3, default_steps=12_000)


if __name__ == "__main__":
    main()
