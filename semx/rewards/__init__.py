"""Reward layers and the stack that combines them (Section 3.1 of the paper)."""

from semx.rewards.stack import RewardStack, combine

__all__ = ["RewardStack", "combine"]
