"""A search policy whose goals come from outside: the high-level env's actions."""

from __future__ import annotations

import numpy as np

from mass_rl.search.policy import Goal, SearchContext, SearchPolicy
from mass_rl.search.top_down import TopDownCells

__all__ = ["ExternalSearchPolicy"]


class ExternalSearchPolicy(SearchPolicy):
    """Goes to the cell given by :meth:`set_goal`; an unreachable one becomes the nearest reachable.

    The budget is counted as for any :class:`SearchPolicy`, so a high-level
    env that sets each goal and an agent that draws its own spend the same.

    Args:
        goals_per_phase: keyword-only; navigation goals per phase (paper: 5).

    Examples:
        >>> from mass_rl.navigation import LatticePose, Traversability
        >>> policy = ExternalSearchPolicy()
        >>> policy.reset(seed=0)
        >>> policy.set_goal((40, 30))
        >>> policy.next_goals(vmap=None, traversability=Traversability(),
        ...                   pose=LatticePose((0, 0), 0, 1, True), phase=0)
        [(8, -2)]
    """

    def __init__(self, *, goals_per_phase: int = 5):
        super().__init__(goals_per_phase=goals_per_phase)
        self.cells = TopDownCells()
        self._goal: tuple[int, int] | None = None

    def set_goal(self, index: tuple[int, int]) -> None:
        """The top-down cell ``(i, j)`` the next goal goes to.

        Raises:
            ValueError: for a cell off the map.
        """
        self.cells.to_cell(index)  # validates
        self._goal = (int(index[0]), int(index[1]))

    def propose(self, context: SearchContext) -> list[Goal]:
        """The set cell, or the reachable cell nearest it; ``[]`` if none is reachable.

        Raises:
            RuntimeError: when no goal was set since the last one was used.
        """
        if self._goal is None:
            raise RuntimeError("ExternalSearchPolicy: call set_goal(cell) before each goal")
        goal, self._goal = self._goal, None
        reachable = context.reachable
        if not reachable.any():
            return []
        if not reachable[goal]:  # top-down indices are the lattice's array indices
            rows, cols = np.nonzero(reachable)
            nearest = np.argmin((rows - goal[0]) ** 2 + (cols - goal[1]) ** 2)  # ties: C order
            goal = (int(rows[nearest]), int(cols[nearest]))
        return [self.cells.to_cell(goal)]
