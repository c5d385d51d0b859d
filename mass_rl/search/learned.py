"""The imitation-trained search behind the :class:`SearchPolicy` interface (``search=learned``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from mass_rl.search.network import SemanticSearchPolicy, load_search_checkpoint, masked_log_probs
from mass_rl.search.observation import context_observation
from mass_rl.search.policy import Goal, SearchContext, SearchPolicy
from mass_rl.search.top_down import TopDownCells

__all__ = ["LearnedSearchPolicy"]


class LearnedSearchPolicy(SearchPolicy):
    """A goal drawn from a :class:`SemanticSearchPolicy`'s softmax over the reachable cells.

    Args:
        checkpoint: keyword-only; a file written by ``train.py algo=bc`` (or give ``net``).
        net: keyword-only; the network itself.
        goals_per_phase: keyword-only; navigation goals per phase (paper: 5).
        argmax: keyword-only; take the most likely cell instead of sampling.
        temperature: keyword-only; the logits are divided by it before the softmax (> 0).

    Raises:
        ValueError: for neither or both of ``checkpoint`` and ``net``, or a
            non-positive temperature.
        CheckpointError: for a file that is no search checkpoint.

    Examples:
        >>> from mass_rl.mapping import SemanticVoxelMap
        >>> from mass_rl.navigation import LatticePose, Traversability
        >>> policy = LearnedSearchPolicy(net=SemanticSearchPolicy())
        >>> policy.reset(seed=0)
        >>> goals = policy.next_goals(vmap=SemanticVoxelMap(), traversability=Traversability(),
        ...                           pose=LatticePose((0, 0), 0, 1, True), phase=0)
        >>> len(goals), policy.budget.remaining(0)
        (1, 4)
    """

    def __init__(
        self,
        *,
        checkpoint: str | Path | None = None,
        net: SemanticSearchPolicy | None = None,
        goals_per_phase: int = 5,
        argmax: bool = False,
        temperature: float = 1.0,
    ):
        super().__init__(goals_per_phase=goals_per_phase)
        if (checkpoint is None) == (net is None):
            raise ValueError("give exactly one of checkpoint= and net=")
        if not (math.isfinite(temperature) and temperature > 0):
            raise ValueError(f"temperature must be a positive number, got {temperature!r}")
        self.net = load_search_checkpoint(checkpoint)[0] if net is None else net.eval()
        self.argmax = bool(argmax)
        self.temperature = float(temperature)
        self.cells = TopDownCells()

    @torch.inference_mode()
    def probabilities(self, context: SearchContext) -> torch.Tensor:
        """The goal distribution ``(X, Y)`` over the top-down cells (0 where unreachable)."""
        observation = context_observation(context, budget=self.budget)
        logits = self.net(observation[None])[0] / self.temperature
        allowed = torch.from_numpy(np.ascontiguousarray(context.reachable))
        return masked_log_probs(logits, allowed).exp()

    def propose(self, context: SearchContext) -> list[Goal]:
        """One cell drawn from :meth:`probabilities` (its mode with ``argmax``); ``[]`` if none."""
        if not context.reachable.any():
            return []
        probs = self.probabilities(context)
        if self.argmax:
            index = np.unravel_index(int(probs.argmax()), self.cells.shape)
            return [self.cells.to_cell(index)]
        cell = self.cells.sample(probs, rng=self.rng, allowed=context.reachable)
        return [] if cell is None else [cell]
