"""What the learned search sees: the top-down class map plus the agent's own planes.

One function builds it, :func:`search_observation`, for every user: the
learned policy inside :class:`~mass_rl.agent.MassAgent`, the high-level
:class:`~mass_rl.search.SemanticSearchEnv` and the imitation dataset, so a
policy trained on one meets exactly the same input in the others. The
planes, in :data:`SEARCH_PLANES` order after the map's class channels:

- ``agent``: 1 at the agent's cell, 0.6 at the cell it faces;
- ``seen``: cells whose floor disk the map has observed
  (:attr:`~mass_rl.navigation.Traversability.seen`);
- ``reachable``: cells the agent can walk to (the action mask);
- ``phase``: 0 everywhere in the walkthrough, 1 in the unshuffle;
- ``goals_left``: the goals the phase has left over its allowance, everywhere.

Every value is rounded to a multiple of 1/255, so the observation stores
exactly in uint8 (:func:`to_uint8`), as the imitation dataset does.
"""

from __future__ import annotations

import numpy as np
import torch

from envs.sim.core import STEPS
from mass_rl.navigation import LatticePose, Traversability
from mass_rl.search.budget import SearchBudget
from mass_rl.search.policy import SearchContext
from mass_rl.search.top_down import TopDownCells

__all__ = [
    "SEARCH_CELL_SIZE",
    "SEARCH_PLANES",
    "context_observation",
    "from_uint8",
    "search_observation",
    "to_uint8",
]

SEARCH_PLANES = ("agent", "seen", "reachable", "phase", "goals_left")
SEARCH_CELL_SIZE = 0.25  # metres: the top-down cells are the navigation lattice's
_LEVELS = 255.0


def context_observation(
    context: SearchContext, *, budget: SearchBudget, top_down: torch.Tensor | None = None
) -> torch.Tensor:
    """:func:`search_observation` of a search policy's context, before its goal is spent.

    Args:
        context: what the policy sees (:meth:`~mass_rl.search.SearchPolicy.context`).
        budget: keyword-only; the policy's goal budget (goals left in the phase).
        top_down: keyword-only; the map's ``(C, X, Y)`` top-down view if already at
            hand (the map Transform's output); default: computed from ``context.vmap``.

    Returns:
        The observation.

    Raises:
        ValueError: when the context has no map and no ``top_down`` is given.
    """
    if top_down is None:
        if context.vmap is None:
            raise ValueError("the learned search needs the map: pass vmap to next_goals")
        top_down = context.vmap.top_down(cell_size=SEARCH_CELL_SIZE)
    return search_observation(
        top_down,
        traversability=context.traversability,
        pose=context.pose,
        reachable=context.reachable,
        phase=context.phase,
        goals_left=budget.remaining(context.phase),
        goals_per_phase=budget.goals_per_phase,
    )


def search_observation(
    top_down: torch.Tensor,
    *,
    traversability: Traversability,
    pose: LatticePose,
    reachable: np.ndarray,
    phase: int,
    goals_left: int,
    goals_per_phase: int,
    cells: TopDownCells | None = None,
) -> torch.Tensor:
    """The search policy's input: ``(C + 5, X, Y)`` float32 in ``[0, 1]``.

    Args:
        top_down: ``(C, X, Y)`` class probabilities, e.g.
            ``SemanticVoxelMap.top_down(cell_size=0.25)`` or the map
            Transform's ``("map", "top_down")``.
        traversability: keyword-only; the agent's traversability (its ``seen`` cells).
        pose: keyword-only; the agent's lattice pose.
        reachable: keyword-only; bool lattice-shaped, the cells the agent can walk to.
        phase: keyword-only; 0 (walkthrough) or 1 (unshuffle).
        goals_left: keyword-only; goals the phase may still set.
        goals_per_phase: keyword-only; the phase's allowance (> 0).
        cells: keyword-only; the top-down cells (default: the default grid at 0.25 m,
            whose cells are the lattice's).

    Returns:
        The observation, class channels first, then :data:`SEARCH_PLANES`.

    Raises:
        ValueError: when the map's cells are not the lattice's (another grid or cell size).

    Examples:
        >>> from mass_rl.navigation import Traversability
        >>> trav = Traversability()
        >>> obs = search_observation(
        ...     torch.zeros(3, 64, 64), traversability=trav,
        ...     pose=LatticePose((0, 0), 0, 1, True), reachable=trav.free,
        ...     phase=1, goals_left=5, goals_per_phase=5)
        >>> obs.shape, obs[3, 32, 32].item(), round(obs[3, 33, 32].item(), 6), obs[6, 0, 0].item()
        (torch.Size([8, 64, 64]), 1.0, 0.6, 1.0)
    """
    cells = TopDownCells() if cells is None else cells
    lattice = traversability.lattice
    if tuple(top_down.shape[-2:]) != lattice.shape or cells.shape != lattice.shape:
        raise ValueError(
            f"the top-down map {tuple(top_down.shape[-2:])} must have the lattice's cells "
            f"{lattice.shape}: use the default grid and cell_size=0.25"
        )
    agent = np.zeros(lattice.shape, dtype=np.float32)
    du, dv = STEPS[pose.yaw_index]
    ahead = (pose.cell[0] + du, pose.cell[1] + dv)
    if lattice.contains(ahead):
        agent[lattice.index(ahead)] = 0.6
    agent[lattice.index(pose.cell)] = 1.0
    planes = np.stack(
        [
            agent,
            traversability.seen,
            np.asarray(reachable, dtype=bool),
            np.full(lattice.shape, float(phase)),
            np.full(lattice.shape, goals_left / max(goals_per_phase, 1)),
        ]
    ).astype(np.float32)
    observation = torch.cat([top_down.float().clamp(0, 1), torch.from_numpy(planes)])
    return torch.round(observation * _LEVELS) / _LEVELS


def to_uint8(observation: torch.Tensor) -> torch.Tensor:
    """An observation stored exactly in uint8 (its class channels are multiples of 1/255)."""
    return torch.round(observation * _LEVELS).to(torch.uint8)


def from_uint8(stored: torch.Tensor) -> torch.Tensor:
    """Back from :func:`to_uint8`: float32 in ``[0, 1]``."""
    return stored.float() / _LEVELS
