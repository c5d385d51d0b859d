"""Shortest paths on the lattice: one cached multi-source Dijkstra per goal set and map.

The search runs *from the goals* (``scipy.sparse.csgraph.dijkstra`` with
``min_only=True``) on the undirected graph of
:meth:`~mass_rl.navigation.traversability.Traversability.graph`: one search
gives, for every cell, the distance to the nearest goal and the next cell
towards it. The result does not depend on where the agent is, so it serves
every step of the walk and is recomputed only when the goals or the
traversability (its ``version``) change; :attr:`LatticePlanner.searches`
counts the searches run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import dijkstra

from mass_rl.navigation.lattice import Cell
from mass_rl.navigation.traversability import Traversability

__all__ = ["LatticePath", "LatticePlanner"]

_NO_NODE = -9999  # scipy's predecessor for a source or an unreachable node


@dataclass(frozen=True)
class LatticePath:
    """A shortest path of 4-connected moves.

    Args:
        cells: from the start to the goal, both included.
        goal: index, in the goals given to :meth:`LatticePlanner.plan`, of the goal reached.
    """

    cells: tuple[Cell, ...]
    goal: int

    @property
    def length(self) -> int:
        """Moves along the path."""
        return len(self.cells) - 1


@dataclass(frozen=True)
class _Search:
    distances: np.ndarray  # (N,) moves to the nearest goal, inf where unreachable
    predecessors: np.ndarray  # (N,) next node towards that goal; _NO_NODE at goals
    sources: np.ndarray  # (N,) the nearest goal's node
    goal_of_node: dict[int, int]  # goal node -> its first index in the goals given


class LatticePlanner:
    """Shortest paths to the nearest of several goal cells, cached until something changes.

    Args:
        traversability: the free cells and edges to plan on.

    Examples:
        >>> planner = LatticePlanner(Traversability())
        >>> path = planner.plan((0, 0), [(3, 0), (0, -2)])
        >>> path.length, path.cells[-1], path.goal
        (2, (0, -2), 1)
        >>> _ = planner.plan((0, -1), [(3, 0), (0, -2)])  # same goals, same map: no new search
        >>> planner.searches
        1
    """

    def __init__(self, traversability: Traversability):
        self.traversability = traversability
        self.lattice = traversability.lattice
        self.searches = 0
        self._key: tuple | None = None
        self._search: _Search | None = None

    def plan(self, start: Cell, goals: Sequence[Cell]) -> LatticePath | None:
        """The shortest path from ``start`` to the nearest reachable goal.

        Args:
            start: the agent's cell.
            goals: candidate goal cells; those off the lattice are unreachable.

        Returns:
            The path, or ``None`` if no goal is reachable.

        Raises:
            ValueError: for no goals, or a start off the lattice.
        """
        node = self.lattice.node(start)
        search = self._searched(goals)
        if not np.isfinite(search.distances[node]):
            return None
        nodes = [node]
        # Walking the predecessors is O(path length): the search itself is scipy's.
        while search.predecessors[nodes[-1]] != _NO_NODE:
            nodes.append(int(search.predecessors[nodes[-1]]))
        return LatticePath(
            tuple(self.lattice.cell(n) for n in nodes),
            search.goal_of_node[int(search.sources[node])],
        )

    def distances(self, goals: Sequence[Cell]) -> np.ndarray:
        """Moves from every cell to the nearest goal (from one cell: to every cell, the graph
        being undirected).

        Args:
            goals: goal cells; those off the lattice are ignored.

        Returns:
            float ``lattice.shape``; ``inf`` where no goal is reachable.

        Raises:
            ValueError: for no goals.

        Examples:
            >>> planner = LatticePlanner(Traversability())
            >>> float(planner.distances([(0, 0)])[planner.lattice.index((2, -3))])
            5.0
        """
        return self._searched(goals).distances.reshape(self.lattice.shape)

    def _searched(self, goals: Sequence[Cell]) -> _Search:
        """The search for ``goals`` on the current graph, run only if either changed."""
        cells = [tuple(int(c) for c in goal) for goal in goals]
        if not cells:
            raise ValueError("goals must hold at least one cell (u, v)")
        goal_of_node: dict[int, int] = {}
        for index, cell in enumerate(cells):
            if self.lattice.contains(cell):
                goal_of_node.setdefault(self.lattice.node(cell), index)
        key = (tuple(goal_of_node.items()), self.traversability.version)
        if key != self._key:
            self._search = self._run(goal_of_node)
            self._key = key
        return self._search

    def _run(self, goal_of_node: dict[int, int]) -> _Search:
        self.searches += 1
        n = self.lattice.num_nodes
        if not goal_of_node:
            unreachable = np.full(n, np.inf)
            return _Search(unreachable, np.full(n, _NO_NODE), np.full(n, _NO_NODE), {})
        distances, predecessors, sources = dijkstra(
            self.traversability.graph(),
            directed=False,
            indices=list(goal_of_node),
            return_predecessors=True,
            min_only=True,
        )
        return _Search(distances, predecessors, sources, goal_of_node)
