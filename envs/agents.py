"""Baseline agents that need no learning."""

from __future__ import annotations

import numpy as np

__all__ = ["RandomAgent"]


class RandomAgent:
    """Uniformly random actions: the floor every method must beat.

    Args:
        num_actions: size of the action set.
        seed: seed of the agent's generator.

    Examples:
        >>> agent = RandomAgent(num_actions=4, seed=0)
        >>> agent.reset({})
        >>> 0 <= agent.act({}) < 4
        True
    """

    privileged = False

    def __init__(self, *, num_actions: int, seed: int = 0):
        if num_actions < 1:
            raise ValueError(f"num_actions must be >= 1, got {num_actions}")
        self.num_actions = int(num_actions)
        self.seed = int(seed)
        self._rng = np.random.default_rng(self.seed)

    def reset(self, obs: dict) -> None:
        """Restart the generator, so an episode's actions depend on the seed alone."""
        del obs
        self._rng = np.random.default_rng(self.seed)

    def act(self, obs: dict) -> int:
        """A uniformly random action index."""
        del obs
        return int(self._rng.integers(self.num_actions))
