"""The one sample budget every training command counts against (DESIGN.md).

A simulator step is one render of the environment: an env step, or one
image collected for the segmenter. ``algo=bc`` and ``algo=ppo`` compare
"under the same budget" because both spend from a :class:`SimStepBudget`.
"""

from __future__ import annotations

__all__ = ["BudgetExceededError", "SimStepBudget"]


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
