"""The learning agent: DDPG, its replay buffer and its exploration noise."""

from semx.agent.buffer import Batch, ReplayBuffer
from semx.agent.ddpg import DDPG, Actor, Critic
from semx.agent.noise import GaussianNoise, LinearSchedule, OUNoise, make_noise

__all__ = ["DDPG", "Actor", "Batch", "Critic", "GaussianNoise", "LinearSchedule", "OUNoise", "ReplayBuffer", "make_noise"]
