"""The one sample budget every training command counts against (docs/design.md).

A simulator step is one render of the environment: an env step, or one
image collected for the segmenter. ``algo=bc`` and ``algo=ppo`` compare
"under the same budget" because both spend from a :class:`SimStepBudget`.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

__all__ = ["BudgetExceededError", "BudgetShares", "SharedBudgetSlot", "SimStepBudget"]


class BudgetExceededError(RuntimeError):
    """Raised when spending would go past the budget."""


class SimStepBudget:
    """A counter of simulator steps with a hard limit.

    Args:
        sim_steps: the budget (``budget.sim_steps`` in the configs).
        used: keyword-only; steps already spent (e.g. by a run being resumed).

    Raises:
        ValueError: for a negative budget or usage, or usage above the budget.

    Examples:
        >>> budget = SimStepBudget(100, used=40)
        >>> budget.spend(50)
        >>> budget.used, budget.remaining
        (90, 10)
        >>> budget.spend(11)
        Traceback (most recent call last):
        ...
        mass_rl.budget.BudgetExceededError: spending 11 simulator steps would exceed ...
    """

    def __init__(self, sim_steps: int, *, used: int = 0):
        if int(sim_steps) < 0 or int(used) < 0:
            raise ValueError(f"sim_steps and used must be >= 0, got {sim_steps} and {used}")
        if int(used) > int(sim_steps):
            raise ValueError(f"used ({used}) already exceeds the budget of {sim_steps} steps")
        self.sim_steps = int(sim_steps)
        self.used = int(used)

    @property
    def remaining(self) -> int:
        """Steps left."""
        return self.sim_steps - self.used

    def spend(self, steps: int = 1) -> None:
        """Count ``steps`` simulator steps, or raise without counting them."""
        if steps < 0:
            raise ValueError(f"cannot spend a negative number of steps ({steps})")
        if steps > self.remaining:
            raise BudgetExceededError(
                f"spending {steps} simulator steps would exceed the budget of {self.sim_steps} "
                f"({self.used} used); raise budget.sim_steps or ask for less"
            )
        self.used += steps


class SharedBudgetSlot(SimStepBudget):
    """One worker's share of a budget, its count in shared memory the learner reads.

    Made by :class:`BudgetShares`; pickles into spawned worker processes with its
    shared tensor (torch's multiprocessing reductions), so ``spend`` in a worker is
    seen at once by the parent.
    """

    def __init__(self, counts: torch.Tensor, index: int, limit: int):
        self._counts, self._index = counts, int(index)
        super().__init__(limit, used=int(counts[index]))

    @property
    def used(self) -> int:
        return int(self._counts[self._index])

    @used.setter
    def used(self, value: int) -> None:
        self._counts[self._index] = int(value)


class BudgetShares:
    """A budget split into per-worker shares that worker processes spend on their own.

    A semi-MDP env (one action, many simulator steps) cannot know a batch's cost in
    advance, so the learner cannot stop it at the budget: each worker's env gets a
    share instead and ends its episode when the share is spent
    (:class:`~mass_rl.search.env.SemanticSearchEnv` with ``stop_at_budget=True``).

    Args:
        total: the steps to share out (the last remainder goes to the first workers).
        workers: the number of shares.
        used: keyword-only; each share's steps already spent (a resumed run).

    Examples:
        >>> shares = BudgetShares(10, 3)
        >>> slot = shares.slot(0)
        >>> slot.spend(4)
        >>> shares.used, shares.limits
        (4, [4, 3, 3])
    """

    def __init__(self, total: int, workers: int, *, used: Sequence[int] | None = None):
        if int(workers) < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        base, extra = divmod(int(total), int(workers))
        self.limits = [base + (1 if k < extra else 0) for k in range(int(workers))]
        counts = [0] * int(workers) if used is None else [int(u) for u in used]
        if len(counts) != len(self.limits):
            raise ValueError(f"used has {len(counts)} entries for {workers} workers")
        self.counts = torch.tensor(counts, dtype=torch.int64).share_memory_()

    def slot(self, index: int) -> SharedBudgetSlot:
        """Worker ``index``'s share."""
        return SharedBudgetSlot(self.counts, index, self.limits[index])

    @property
    def used(self) -> int:
        """Steps spent over all shares."""
        return int(self.counts.sum())
