"""The exploration budget: how many navigation goals the search may set in each phase.

The paper's exploration budget (Section 4.4) is a number of navigation
goals per phase, 5 by default (the official code's
``--exploration-budget-one/two``); it varies it from 1 to 15. Steps are not
counted here: a goal lasts until the agent reaches it or gives up on it.
"""

from __future__ import annotations

import operator
from collections import Counter

from mass_rl.budget import BudgetExceededError

__all__ = ["PHASES", "SearchBudget", "check_phase"]

PHASES = (0, 1)  # walkthrough, unshuffle (docs/design.md's ``phase`` key)


def check_phase(phase) -> int:
    """``phase`` as an int, checked to be a phase of the task.

    Args:
        phase: 0 (walkthrough) or 1 (unshuffle); a Python, numpy or one-element torch integer.

    Returns:
        The phase.

    Raises:
        ValueError: for anything else.

    Examples:
        >>> check_phase(1)
        1
    """
    try:
        value = operator.index(phase)
    except TypeError:
        value = None
    if value not in PHASES:
        raise ValueError(f"phase must be 0 (walkthrough) or 1 (unshuffle), got {phase!r}")
    return value


class SearchBudget:
    """Counts the navigation goals set in each phase of an episode against a fixed allowance.

    Args:
        goals_per_phase: keyword-only; goals allowed in each phase (paper: 5);
            0 turns exploration off.

    Raises:
        ValueError: for a negative or non-integer allowance.

    Examples:
        >>> budget = SearchBudget(goals_per_phase=2)
        >>> budget.spend(0)
        >>> budget.remaining(0), budget.remaining(1)
        (1, 2)
        >>> budget.reset()
        >>> budget.remaining(0)
        2
    """

    def __init__(self, *, goals_per_phase: int = 5):
        if isinstance(goals_per_phase, bool) or not isinstance(goals_per_phase, int):
            raise ValueError(f"goals_per_phase must be an int >= 0, got {goals_per_phase!r}")
        if goals_per_phase < 0:
            raise ValueError(f"goals_per_phase must be >= 0, got {goals_per_phase}")
        self.goals_per_phase = goals_per_phase
        self._used: Counter[int] = Counter()

    def reset(self) -> None:
        """Give every phase its whole allowance again (a new episode)."""
        self._used.clear()

    def used(self, phase: int) -> int:
        """Goals set so far in ``phase``.

        Raises:
            ValueError: for a phase other than 0 or 1.
        """
        return self._used[check_phase(phase)]

    def remaining(self, phase: int) -> int:
        """Goals ``phase`` may still set.

        Raises:
            ValueError: for a phase other than 0 or 1.
        """
        return self.goals_per_phase - self.used(phase)

    def spend(self, phase: int) -> None:
        """Count one goal set in ``phase``.

        Raises:
            ValueError: for a phase other than 0 or 1.
            BudgetExceededError: if the phase has no goal left (nothing is counted).
        """
        if not self.remaining(phase):
            raise BudgetExceededError(
                f"phase {phase} has used all {self.goals_per_phase} navigation goals;"
                " check remaining(phase) first or raise goals_per_phase"
            )
        self._used[check_phase(phase)] += 1
