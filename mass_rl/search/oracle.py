"""The "GT Semantic Search" ablation (paper, Table 2): go and look at the true targets.

Privileged, for ablations and expert data only: whoever builds the policy
passes in the ground-truth places of the objects that must be rearranged,
in the agent's relative frame, per phase (e.g. their walkthrough places in
phase 0 and their shuffled places in phase 1). The policy itself reads no
simulator.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np

from envs.sim.world import VISIBILITY_DISTANCE
from mass_rl.navigation import LatticePose, Viewpoint, viewpoints
from mass_rl.search.budget import PHASES, check_phase
from mass_rl.search.policy import Goal, SearchContext, SearchPolicy
from mass_rl.search.top_down import TopDownCells

__all__ = ["EXPERT_SIGMA", "OracleSearchPolicy", "oracle_expert_distribution"]

EXPERT_SIGMA = 0.75  # metres: the expert's modes (paper, Section 3)

OracleTargets = Mapping[int, Sequence[Sequence[float]]]


class OracleSearchPolicy(SearchPolicy):
    """The viewpoints of the nearest target not yet visited in this phase.

    Each target is a 3D point; its goals are :func:`~mass_rl.navigation.viewpoints`
    of it. At every call, first every target one of whose viewpoints the
    agent's pose satisfies in some heading is marked visited (the follower
    has arrived there, and the agent may have looked around since); then
    the unvisited target with the shortest path from the agent to any of
    its viewpoints is chosen. Targets with no reachable viewpoint
    are passed over; ``[]`` once no target is left to go to.

    Args:
        targets: keyword-only; ground truth, phase (0 or 1) -> ``(x, y, z)``
            points in the relative frame; a phase left out has none. Replace
            them at each episode with :meth:`set_targets`.
        goals_per_phase: keyword-only; navigation goals per phase (paper: 5).
        max_distance: keyword-only; how near the eye must come to a target,
            metres (RoomR's visibility distance, 1.5).

    Raises:
        ValueError: for a phase other than 0 or 1, a point that is not 3
            finite numbers, a non-positive ``max_distance`` or a negative
            ``goals_per_phase``.

    Examples:
        >>> from mass_rl.navigation import LatticePose, Traversability, viewpoints
        >>> mug = (1.0, 0.0, 0.8)
        >>> policy = OracleSearchPolicy(targets={0: [mug]})
        >>> policy.reset(seed=0)
        >>> trav, start = Traversability(), LatticePose((0, 0), 0, 1, True)
        >>> goals = policy.next_goals(vmap=None, traversability=trav, pose=start, phase=0)
        >>> goals == viewpoints(mug)
        True
        >>> there = goals[0]
        >>> at_mug = LatticePose(there.cell, there.yaw_index, there.pitch_index, there.standing)
        >>> policy.next_goals(vmap=None, traversability=trav, pose=at_mug, phase=0)
        []
    """

    def __init__(
        self,
        *,
        targets: OracleTargets | None = None,
        goals_per_phase: int = 5,
        max_distance: float = VISIBILITY_DISTANCE,
    ):
        super().__init__(goals_per_phase=goals_per_phase)
        if not (math.isfinite(max_distance) and max_distance > 0):
            raise ValueError(
                f"max_distance must be a positive number of metres, got {max_distance!r}"
            )
        self.max_distance = float(max_distance)
        self.set_targets({} if targets is None else targets)

    def set_targets(self, targets: OracleTargets) -> None:
        """Replace the ground-truth targets (a new episode) and forget the visits.

        Args:
            targets: phase (0 or 1) -> ``(x, y, z)`` points in the relative frame.

        Raises:
            ValueError: for targets that are no mapping, a phase other than 0 or 1, or a
                point that is not 3 finite numbers.
        """
        if not isinstance(targets, Mapping):
            raise ValueError(
                "targets must map each phase to its points, e.g. {0: [(x, y, z)], 1: []};"
                f" got {type(targets).__name__}"
            )
        points = {check_phase(phase): _checked_points(ps, phase) for phase, ps in targets.items()}
        self._targets = {phase: points.get(phase, np.zeros((0, 3))) for phase in PHASES}
        # Viewpoints once per target: they depend on the point only, not on the map.
        self._views: dict[int, list[list[Viewpoint]]] = {
            phase: [viewpoints(p, max_distance=self.max_distance) for p in self._targets[phase]]
            for phase in PHASES
        }
        self._forget_visits()

    @property
    def targets(self) -> dict[int, np.ndarray]:
        """Phase -> ``(K, 3)`` target points (a copy)."""
        return {phase: points.copy() for phase, points in self._targets.items()}

    def reset(self, *, seed: int) -> None:
        """Start an episode: as :meth:`SearchPolicy.reset`, and forget the visits (targets stay).

        Raises:
            ValueError: for a seed that is not an int >= 0.
        """
        super().reset(seed=seed)
        self._forget_visits()

    def propose(self, context: SearchContext) -> list[Goal]:
        """Mark the targets the pose has reached, then the nearest unvisited one's viewpoints."""
        views, visited = self._views[context.phase], self._visited[context.phase]
        visited.update(
            k for k, target in enumerate(views) if any(_reached(v, context.pose) for v in target)
        )
        moves = {
            k: _moves_to(target, context) for k, target in enumerate(views) if k not in visited
        }
        nearest = min(moves, key=moves.get, default=None)  # ties: the first target given
        if nearest is None or not np.isfinite(moves[nearest]):
            return []
        return list(views[nearest])

    def _forget_visits(self) -> None:
        self._visited: dict[int, set[int]] = {phase: set() for phase in PHASES}


def _reached(view: Viewpoint, pose: LatticePose) -> bool:
    """``view`` satisfied in any heading: on arrival the agent looks around (turning away
    from the view's heading) before it asks for the next goal."""
    return replace(view, yaw_index=None).satisfied_by(pose)


def _checked_points(points: Sequence[Sequence[float]], phase) -> np.ndarray:
    """``(K, 3)`` float64 points (``viewpoints`` checks that they are finite)."""
    array = np.asarray(points, dtype=np.float64)
    if array.size == 0:
        return array.reshape(0, 3)
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(
            f"targets[{phase!r}] must be (x, y, z) points, shape (K, 3); got shape {array.shape}"
        )
    return array


def _moves_to(target: list[Viewpoint], context: SearchContext) -> float:
    """Fewest moves from the agent to any of ``target``'s viewpoint cells (``inf`` if none)."""
    lattice = context.traversability.lattice
    cells = [view.cell for view in target if lattice.contains(view.cell)]
    return min((float(context.distances[lattice.index(c)]) for c in cells), default=np.inf)


def oracle_expert_distribution(
    targets: Sequence[Sequence[float]],
    *,
    allowed: np.ndarray | None = None,
    sigma: float = EXPERT_SIGMA,
    cells: TopDownCells | None = None,
) -> np.ndarray:
    """The imitation target (paper, Eq. 2): a Gaussian mixture over the search cells.

    Privileged, for training labels only: one isotropic mode of standard
    deviation ``sigma`` at the x-y place of each target (the objects that must
    be rearranged, in the relative frame), evaluated at each top-down cell's
    lattice point, summed and normalised over the ``allowed`` cells.

    Args:
        targets: ``(x, y[, z])`` points; ``z`` is ignored.
        allowed: keyword-only; bool top-down-shaped, the cells a goal may be
            (the action mask); the mass elsewhere is dropped. ``None``: all.
        sigma: keyword-only; the modes' standard deviation, metres (> 0).
        cells: keyword-only; the top-down cells (default 0.25 m on the default grid).

    Returns:
        float32 top-down-shaped probabilities summing to 1, or all zeros when
        there is no target or no allowed cell near one (nothing to imitate).

    Raises:
        ValueError: for a non-positive ``sigma``, targets that are no points,
            or an ``allowed`` mask of the wrong shape.

    Examples:
        >>> p = oracle_expert_distribution([(1.0, 0.0, 0.8)])
        >>> float(p.sum()), np.unravel_index(p.argmax(), p.shape)
        (1.0, (np.int64(36), np.int64(32)))
    """
    cells = TopDownCells() if cells is None else cells
    if not (math.isfinite(sigma) and sigma > 0):
        raise ValueError(f"sigma must be a positive number of metres, got {sigma!r}")
    where = cells.points()  # (X, Y, 2)
    if not len(targets):
        return np.zeros(where.shape[:2], dtype=np.float32)
    points = np.asarray(targets, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] not in (2, 3) or not np.isfinite(points).all():
        raise ValueError(f"targets must be finite (x, y) or (x, y, z) points, got {targets!r}")
    squared = ((where[:, :, None, :] - points[None, None, :, :2]) ** 2).sum(-1)
    density = np.exp(-squared / (2 * sigma**2)).sum(-1)
    if allowed is not None:
        allowed = np.asarray(allowed, dtype=bool)
        if allowed.shape != density.shape:
            raise ValueError(f"allowed must have shape {density.shape}, got {allowed.shape}")
        density = density * allowed
    total = density.sum()
    # Below 1e-12 of a mode's peak nothing near a target is allowed: no label, not noise.
    if not total > 1e-12:
        return np.zeros(density.shape, dtype=np.float32)
    return (density / total).astype(np.float32)
