"""LatticePlanner on hand-made lattices with known shortest paths, and its search cache."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mass_rl.mapping import VoxelGrid
from mass_rl.navigation import LatticePlanner, Traversability

GRID = VoxelGrid()


def voxels_at(cells) -> np.ndarray:
    """An obstacle grid with one voxel right at each cell's point: it blocks that cell only."""
    grid = np.zeros(GRID.shape[:2], dtype=bool)
    for u, v in cells:
        i, j = GRID.world_to_index(torch.tensor([u * 0.25 + 0.01, v * 0.25 + 0.01, 0.0]))[:2]
        grid[i, j] = True
    return grid


def planner_with(cells=()) -> LatticePlanner:
    trav = Traversability()
    trav.update(voxels_at(cells))
    return LatticePlanner(trav)


def assert_valid(path, planner):
    """Unit 4-connected steps between free cells, never over a blocked edge."""
    trav = planner.traversability
    for a, b in zip(path.cells, path.cells[1:], strict=False):
        assert abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1
        assert trav.is_free(b) and not trav.is_blocked(a, b)


def test_open_floor_paths_are_manhattan_long():
    planner = planner_with()
    path = planner.plan((0, 0), [(3, -4)])
    assert path.length == 7 and path.cells[0] == (0, 0) and path.cells[-1] == (3, -4)
    assert_valid(path, planner)
    assert planner.plan((2, 2), [(2, 2)]).cells == ((2, 2),)


def test_a_wall_with_a_gap_is_passed_through_the_gap():
    wall = [(2, v) for v in range(-10, 11) if v != 4]
    planner = planner_with(wall)
    path = planner.plan((0, 0), [(4, 0)])
    assert path.length == 4 + 4 + 4  # over to v = 4, through, back
    assert (2, 4) in path.cells
    assert_valid(path, planner)


def test_an_enclosed_goal_is_unreachable():
    ring = [(u, v) for u in range(3, 8) for v in range(-2, 3) if u in (3, 7) or v in (-2, 2)]
    planner = planner_with(ring)
    assert planner.plan((0, 0), [(5, 0)]) is None
    assert np.isinf(planner.distances([(5, 0)])[planner.lattice.index((0, 0))])
    assert planner.plan((5, 0), [(5, 1)]).length == 1, "inside the ring it is reachable"


def test_a_blocked_edge_forces_a_detour():
    planner = planner_with()
    assert planner.plan((0, 0), [(1, 0)]).length == 1
    planner.traversability.mark_blocked((0, 0), (1, 0))
    path = planner.plan((0, 0), [(1, 0)])
    assert path.length == 3
    assert_valid(path, planner)


def test_the_nearest_reachable_goal_wins():
    ring = [(u, v) for u in range(1, 4) for v in range(-1, 2) if (u, v) != (2, 0)]
    planner = planner_with(ring)  # (2, 0) is walled in, 2 moves away
    path = planner.plan((0, 0), [(99, 0), (2, 0), (0, -5), (0, 4)])
    assert path.goal == 3 and path.cells[-1] == (0, 4) and path.length == 4
    assert planner.plan((0, 0), [(99, 0)]) is None, "goals off the lattice are unreachable"


def test_distances_from_one_cell_reach_every_cell():
    planner = planner_with([(1, 0)])
    distances = planner.distances([(0, 0)])
    assert distances.shape == planner.lattice.shape
    assert distances[planner.lattice.index((2, 0))] == 4  # round the blocked cell
    assert np.isinf(distances[planner.lattice.index((1, 0))])


def test_it_does_not_search_again_unless_the_goals_or_the_map_change():
    planner = planner_with([(2, 0)])
    goals = [(4, 0), (-3, 3)]
    walk = planner.plan((0, 0), goals).cells
    for cell in walk:  # the whole walk plans from one search
        planner.plan(cell, goals)
    planner.traversability.update(voxels_at([(2, 0)]))  # the same map again
    planner.traversability.mark_visited((0, 0))  # already free
    assert planner.searches == 1
    planner.plan((0, 0), [(4, 0)])
    assert planner.searches == 2, "new goals"
    planner.traversability.update(voxels_at([(2, 0), (1, 1)]))
    planner.plan((0, 0), [(4, 0)])
    assert planner.searches == 3, "new map"
    planner.plan((0, 0), [(-1, 0), (4, 0)])
    planner.plan((0, 0), [(99, 99), (-1, 0), (4, 0)])
    assert planner.searches == 5, "the goal indices moved: a path reports the right one"
    assert planner.plan((0, 0), [(99, 99), (4, 0), (-1, 0)]).goal == 2


def test_bad_queries_are_refused():
    planner = planner_with()
    with pytest.raises(ValueError, match="at least one"):
        planner.plan((0, 0), [])
    with pytest.raises(ValueError, match="off the lattice"):
        planner.plan((40, 0), [(0, 0)])
