"""Map-free search baselines: uniform random goals and the nearest frontier.

Both read only the traversability and the agent's pose. "Reachable" means a
finite path length from the agent's cell on the current traversability (the
planner's multi-goal Dijkstra, run from the agent), the agent's own cell
excluded: a goal there would spend a goal of the budget on no move.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from envs.sim.core import STEPS
from mass_rl.navigation import Cell, Lattice, Viewpoint
from mass_rl.search.policy import Goal, SearchContext, SearchPolicy

__all__ = ["FrontierSearchPolicy", "RandomSearchPolicy"]

# 4-neighbourhood: a frontier touches unseen space across an edge the agent could walk.
_CROSS = ndimage.generate_binary_structure(2, 1)


class RandomSearchPolicy(SearchPolicy):
    """A cell drawn uniformly from the reachable free cells (the official code's default).

    Args:
        goals_per_phase: keyword-only; navigation goals per phase (paper: 5).

    Raises:
        ValueError: for a negative ``goals_per_phase``.

    Examples:
        >>> from mass_rl.navigation import LatticePose, Traversability
        >>> policy = RandomSearchPolicy()
        >>> policy.reset(seed=0)
        >>> trav = Traversability()
        >>> goals = policy.next_goals(vmap=None, traversability=trav,
        ...                           pose=LatticePose((0, 0), 0, 1, True), phase=0)
        >>> len(goals), trav.is_free(goals[0]), goals[0] != (0, 0)
        (1, True, True)
    """

    def propose(self, context: SearchContext) -> list[Goal]:
        """One uniformly drawn reachable cell; ``[]`` if the agent can reach none."""
        return _random_reachable_cell(context, self.rng)


class FrontierSearchPolicy(SearchPolicy):
    """The nearest frontier by path length; a random reachable cell once no frontier is left.

    A *frontier* is a reachable cell that the map has seen
    (:meth:`~mass_rl.navigation.Traversability.is_seen`: some observed voxel,
    floor or obstacle, in its disk) and that has an unseen 4-neighbour on the
    lattice; the lattice's border is no frontier. Seen cells come from the
    traversability (feed it ``update(obstacles, seen=...)``): with no seen
    cell at all there is no frontier, and the goals are random. Ties in path
    length go to the first cell in lattice order. The goal faces the first
    unseen neighbour (in ``envs.sim.core.STEPS`` order), so arriving turns
    the camera to the unknown.

    Args:
        goals_per_phase: keyword-only; navigation goals per phase (paper: 5).

    Raises:
        ValueError: for a negative ``goals_per_phase``.

    Examples:
        >>> import numpy as np
        >>> from mass_rl.navigation import LatticePose, Traversability
        >>> trav = Traversability()
        >>> seen = np.zeros((320, 320), dtype=bool)
        >>> seen[160:180, 150:170] = True  # floor seen from x = 0 to 1 m, y = -0.5 to 0.5 m
        >>> _ = trav.update(np.zeros((320, 320), dtype=bool), seen=seen)
        >>> policy = FrontierSearchPolicy()
        >>> policy.reset(seed=0)
        >>> policy.next_goals(vmap=None, traversability=trav,
        ...                   pose=LatticePose((3, 0), 0, 1, True), phase=0)
        [Viewpoint(cell=(4, 0), yaw_index=0, pitch_index=None, standing=None)]
    """

    def propose(self, context: SearchContext) -> list[Goal]:
        """The nearest frontier facing the unseen, else one random reachable cell (or ``[]``)."""
        seen = context.traversability.seen
        frontier = context.reachable & seen & ndimage.binary_dilation(~seen, _CROSS)
        if not frontier.any():
            return _random_reachable_cell(context, self.rng)
        lattice = context.traversability.lattice
        cell = lattice.cell(int(np.argmin(np.where(frontier, context.distances, np.inf))))
        return [Viewpoint(cell, yaw_index=_towards_unseen(cell, seen, lattice))]


def _random_reachable_cell(context: SearchContext, rng: np.random.Generator) -> list[Cell]:
    """One cell drawn uniformly from ``context.reachable`` with ``rng``; ``[]`` if none.

    Args:
        context: the search context.
        rng: the policy's generator.

    Returns:
        ``[cell]`` or ``[]``.
    """
    nodes = np.flatnonzero(context.reachable)  # C order: the lattice's node numbers
    if not len(nodes):
        return []
    return [context.traversability.lattice.cell(int(rng.choice(nodes)))]


def _towards_unseen(cell: Cell, seen: np.ndarray, lattice: Lattice) -> int:
    """The heading index of ``cell``'s first unseen 4-neighbour (``cell`` must be a frontier)."""
    a, b = lattice.index(cell)
    beyond_border_seen = np.pad(seen, 1, constant_values=True)  # the border is no frontier
    unseen = [not beyond_border_seen[a + 1 + du, b + 1 + dv] for du, dv in STEPS]
    return unseen.index(True)
