"""The search-policy interface: from the current phase's map and the agent's pose to goals.

The contract, for every policy:

- :meth:`SearchPolicy.reset` (``seed=``) starts an episode: it seeds the
  policy's generator (the only source of its random choices, so the same
  seed and the same observations give the same goals), gives both phases
  their whole budget and forgets what the policy noted in the last episode.
  :meth:`SearchPolicy.next_goals` before the first reset is an error.
- :meth:`SearchPolicy.next_goals` is called once per navigation goal: at
  the start of a phase and whenever the agent has reached (or given up on)
  the previous goal. It returns goals of which any one will do
  (:meth:`~mass_rl.navigation.PathFollower.set_goals` heads for the nearest
  reachable one). Each non-empty answer spends one goal of the phase's
  :class:`~mass_rl.search.budget.SearchBudget`; an empty list means the
  phase's exploration is over: its budget is spent, or the policy has
  nothing left to look for or no reachable cell to go to.
- Subclasses implement :meth:`SearchPolicy.propose`, which sees a
  :class:`SearchContext`: the inputs plus the path lengths from the agent.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from mass_rl.mapping import SemanticVoxelMap
from mass_rl.navigation import Cell, LatticePlanner, LatticePose, Traversability, Viewpoint
from mass_rl.search.budget import SearchBudget, check_phase

__all__ = ["Goal", "SearchContext", "SearchPolicy"]

Goal = Cell | Viewpoint


@dataclass(frozen=True)
class SearchContext:
    """What a policy may read when it chooses goals: observations only.

    Args:
        vmap: the current phase's semantic map (``None`` for policies that do not read it).
        traversability: the free cells and edges the agent plans on.
        pose: the agent's lattice pose.
        phase: 0 (walkthrough) or 1 (unshuffle).
        distances: float ``lattice.shape``: moves from the agent's cell to
            each cell, ``inf`` where unreachable (read-only).
    """

    vmap: SemanticVoxelMap | None
    traversability: Traversability
    pose: LatticePose
    phase: int
    distances: np.ndarray

    @property
    def reachable(self) -> np.ndarray:
        """Bool ``lattice.shape``: the cells the agent can walk to, its own cell excluded."""
        return np.isfinite(self.distances) & (self.distances > 0)


class SearchPolicy(ABC):
    """Chooses where the agent goes next while it explores a phase (contract: module docs).

    Args:
        goals_per_phase: keyword-only; navigation goals per phase (paper: 5), see
            :class:`~mass_rl.search.budget.SearchBudget`.

    Raises:
        ValueError: for a negative ``goals_per_phase``.

    Attributes:
        budget: the goals set and left in each phase of the current episode.
    """

    def __init__(self, *, goals_per_phase: int = 5):
        self.budget = SearchBudget(goals_per_phase=goals_per_phase)
        self._rng: np.random.Generator | None = None
        self._planner: LatticePlanner | None = None

    @property
    def rng(self) -> np.random.Generator:
        """The episode's generator, seeded by :meth:`reset`.

        Raises:
            RuntimeError: before the first :meth:`reset`.
        """
        self._check_reset()
        return self._rng

    def reset(self, *, seed: int) -> None:
        """Start an episode: seed the generator and restore both phases' budgets.

        Subclasses that keep per-episode notes override this and call it.

        Args:
            seed: an int >= 0, e.g. from the config's seed and the episode.

        Raises:
            ValueError: for a seed that is not an int >= 0.
        """
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"seed must be an int >= 0, got {seed!r}")
        self._rng = np.random.default_rng(int(seed))
        self.budget.reset()

    def next_goals(
        self,
        *,
        vmap: SemanticVoxelMap | None,
        traversability: Traversability,
        pose: LatticePose,
        phase: int,
    ) -> list[Goal]:
        """The goals for the agent's next navigation, or ``[]`` when the phase's search is over.

        Args:
            vmap: the current phase's map (``None`` is fine for policies that do not read it).
            traversability: the agent's traversability (keep it current with the map).
            pose: the agent's pose, e.g. ``LatticePose.from_pose(obs["pose"], trav.lattice)``.
            phase: 0 (walkthrough) or 1 (unshuffle).

        Returns:
            Cells or viewpoints, any one of which will do; ``[]``: stop exploring this phase.

        Raises:
            RuntimeError: before the first :meth:`reset`.
            ValueError: for a phase other than 0 or 1, or a pose that is no ``LatticePose``.
        """
        self._check_reset()
        phase = check_phase(phase)
        if not isinstance(pose, LatticePose):
            raise ValueError(
                "pose must be a LatticePose, e.g. LatticePose.from_pose(obs['pose'],"
                f" traversability.lattice); got {type(pose).__name__}"
            )
        if not self.budget.remaining(phase):
            return []
        goals = self.propose(self.context(vmap, traversability, pose, phase))
        if goals:
            self.budget.spend(phase)
        return goals

    def context(
        self,
        vmap: SemanticVoxelMap | None,
        traversability: Traversability,
        pose: LatticePose,
        phase: int,
    ) -> SearchContext:
        """What :meth:`propose` sees for these inputs: they and the path lengths from the agent."""
        distances = self._planner_for(traversability).distances([pose.cell]).view()
        distances.flags.writeable = False  # a view of the planner's cached search
        return SearchContext(vmap, traversability, pose, phase, distances)

    @abstractmethod
    def propose(self, context: SearchContext) -> list[Goal]:
        """The next goals given ``context``; ``[]`` if there is nothing left to explore.

        Draw random choices from :attr:`rng` only. Called by :meth:`next_goals`
        while the phase has budget left.
        """

    def _check_reset(self) -> None:
        if self._rng is None:
            raise RuntimeError(f"{type(self).__name__}: call reset(seed=...) before next_goals")

    def _planner_for(self, traversability: Traversability) -> LatticePlanner:
        # A planner of its own: the follower's caches the search to its goals, not from the agent.
        if self._planner is None or self._planner.traversability is not traversability:
            self._planner = LatticePlanner(traversability)
        return self._planner
