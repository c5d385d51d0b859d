"""Lattice geometry, pose snapping, and Traversability on hand-made obstacle grids."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.sparse import coo_matrix, csr_matrix
from scipy.spatial import cKDTree

from envs.scenes.layout import AGENT_RADIUS
from mass_rl.mapping import VoxelGrid
from mass_rl.navigation import Lattice, LatticePose, Traversability

GRID = VoxelGrid()  # x, y in [-8, 8) m at 0.05 m: 320 x 320 columns, lattice 64 x 64


def empty() -> np.ndarray:
    return np.zeros(GRID.shape[:2], dtype=bool)


def column(x: float, y: float) -> tuple[int, int]:
    """The voxel column holding the relative-frame point ``(x, y)``."""
    return tuple(GRID.world_to_index(torch.tensor([x, y, 0.0]))[:2].tolist())


def blocked_cells(trav: Traversability) -> set[tuple[int, int]]:
    return {trav.lattice.cell(n) for n in np.flatnonzero(~trav.free.ravel())}


class TestLattice:
    def test_default_grid_gives_64_cells_a_side_with_the_start_at_32(self):
        lattice = Lattice.covering(GRID)
        assert lattice.shape == (64, 64) and lattice.origin == (32, 32)
        assert lattice.contains((-32, 31)) and not lattice.contains((32, 0))
        assert lattice.position((3, -2)) == (0.75, -0.5)

    def test_node_and_cell_are_inverse(self):
        lattice = Lattice.covering(GRID)
        cells = [(0, 0), (-32, -32), (31, 31), (5, -7)]
        assert [lattice.cell(lattice.node(c)) for c in cells] == cells
        assert lattice.node((-32, -32)) == 0 and lattice.node((-32, -31)) == 1  # C order
        assert lattice.node((31, 31)) == lattice.num_nodes - 1 == 4095

    def test_off_lattice_cells_and_grids_without_the_start_are_refused(self):
        with pytest.raises(ValueError, match="off the lattice"):
            Lattice.covering(GRID).node((32, 0))
        with pytest.raises(ValueError, match="contain the episode start"):
            Lattice.covering(VoxelGrid(lower=(0.5, 0.0, 0.0), shape=(10, 10, 10)))

    def test_pose_snaps_to_the_nearest_cell_heading_pitch_and_posture(self):
        lattice = Lattice.covering(GRID)
        pose = LatticePose.from_pose(
            torch.tensor([[-0.75, 0.25001, 0.9, -math.pi, math.radians(-30)]]), lattice
        )
        assert pose == LatticePose((-3, 1), 2, 0, False)
        assert LatticePose.from_pose([0, 0, 1.5, -math.pi / 2, 0], lattice).yaw_index == 3
        with pytest.raises(ValueError, match="5 finite numbers"):
            LatticePose.from_pose([0.0, 0.0, 1.5, 0.0], lattice)


class TestInflation:
    def test_a_voxel_blocks_the_cells_whose_disk_holds_its_centre(self):
        """Brute force: the footprint's offsets match the geometry, voxel by voxel."""
        trav, lattice = Traversability(), Lattice.covering(GRID)
        rng = np.random.default_rng(0)
        border = [(0, 0), (319, 319), (0, 200), (317, 2)]  # the grid's edges: nothing wraps
        for i, j in [*rng.integers(150, 170, size=(25, 2)), *border]:
            grid = empty()
            grid[i, j] = True
            trav.update(grid)
            centre = GRID.index_to_world(torch.tensor([i, j, 0]))[:2].double().numpy()
            near = lattice.cell_at(*centre)
            expected = {
                (u, v)
                for u in range(near[0] - 2, near[0] + 3)
                for v in range(near[1] - 2, near[1] + 3)
                if lattice.contains((u, v))
                and math.dist(lattice.position((u, v)), centre) < AGENT_RADIUS
            }
            assert blocked_cells(trav) == expected, (i, j)

    def test_the_radius_sets_the_reach_of_an_obstacle(self):
        grid = empty()
        grid[column(0.175, 0.0)] = True  # voxel centre (0.175, 0.025): 0.177 m from (0, 0)
        trav = Traversability()
        trav.update(grid)
        assert blocked_cells(trav) == {(0, 0), (1, 0)}
        small = Traversability(radius=0.1)
        small.update(grid)
        assert blocked_cells(small) == {(1, 0)}

    def test_a_wall_blocks_the_row_of_cells_it_is_within_the_radius_of(self):
        grid = empty()
        grid[column(0.5, 0.0)[0], :] = True  # a wall at x in [0.5, 0.55): centre 0.525
        trav = Traversability()
        trav.update(grid)
        # Cell u = 2 (x = 0.5) is 0.025 m from it, u = 3 (x = 0.75) 0.225 m: free.
        assert not trav.free[trav.lattice.index((2, 0))[0]].any()
        assert trav.free[trav.lattice.index((3, 0))[0]].all()
        assert trav.free[trav.lattice.index((1, 0))[0]].all()


class TestEvidence:
    def test_unseen_space_is_free_until_an_obstacle_shows(self):
        trav = Traversability()
        assert trav.free.all() and trav.is_free((5, 5))
        grid = empty()
        grid[column(1.25, 1.25)] = True
        version = trav.version
        assert trav.update(grid) is True and trav.version > version
        assert not trav.is_free((5, 5))

    def test_the_same_grid_changes_nothing(self):
        trav = Traversability()
        grid = empty()
        grid[column(1.0, 1.0)] = True
        trav.update(torch.from_numpy(grid))
        version = trav.version
        assert trav.update(grid.copy()) is False and trav.version == version
        neighbour = grid.copy()  # another voxel of the same cell's disk: same free cells
        neighbour[column(0.95, 1.0)] = True
        assert trav.update(neighbour) is False and trav.version == version

    def test_update_copies_the_grid(self):
        trav, grid = Traversability(), empty()
        trav.update(grid)
        grid[column(1.0, 1.0)] = True  # the caller reuses its array
        assert trav.update(grid) is True

    def test_blocked_edges_go_both_ways_and_reset_clears_them(self):
        trav = Traversability()
        version = trav.version
        trav.mark_blocked((0, 0), (1, 0))
        assert trav.is_blocked((1, 0), (0, 0)) and not trav.is_blocked((0, 0), (0, 1))
        assert trav.version == version + 1
        trav.mark_blocked((1, 0), (0, 0))  # already known: no change
        assert trav.version == version + 1
        graph = trav.graph()
        a, b = trav.lattice.node((0, 0)), trav.lattice.node((1, 0))
        assert graph[a, b] == 0 and graph[b, a] == 0 and graph.nnz == 2 * 64 * 63 - 1
        trav.reset()
        assert not trav.is_blocked((0, 0), (1, 0)) and trav.graph().nnz == 2 * 64 * 63

    def test_only_neighbours_on_the_lattice_can_be_blocked(self):
        trav = Traversability()
        with pytest.raises(ValueError, match="4-neighbours"):
            trav.mark_blocked((0, 0), (1, 1))
        with pytest.raises(ValueError, match="off the lattice"):
            trav.mark_blocked((31, 0), (32, 0))

    def test_a_visited_cell_is_free_whatever_the_map_says(self):
        trav, grid = Traversability(), empty()
        grid[column(0.0, 0.0)] = True
        trav.update(grid)
        assert not trav.is_free((0, 0))
        trav.mark_visited((0, 0))
        assert trav.is_free((0, 0))
        trav.reset()
        trav.update(grid)
        assert not trav.is_free((0, 0))

    def test_seen_cells_come_from_the_seen_grid(self):
        trav, seen = Traversability(), empty()
        seen[column(0.5, 0.5)] = True  # floor seen near cell (2, 2)
        version = trav.version
        trav.update(empty(), seen=seen)
        assert trav.is_seen((2, 2)) and not trav.is_seen((0, 0)) and not trav.is_seen((99, 0))
        assert trav.seen.sum() == sum(
            trav.is_seen(trav.lattice.cell(n)) for n in range(trav.lattice.num_nodes)
        )
        assert trav.seen[trav.lattice.index((2, 2))] and not trav.seen.flags.writeable
        assert trav.version == version, "seeing free floor changes no path"
        trav.update(empty())
        assert trav.is_seen((2, 2)), "seen=None keeps the last seen grid"


def disk_reference(trav: Traversability, grid: np.ndarray) -> np.ndarray:
    """Brute force: the lattice cells whose nearest True column centre is within the radius."""
    lattice = trav.lattice
    if not grid.any():
        return np.zeros(lattice.shape, dtype=bool)
    points = [lattice.position(lattice.cell(n)) for n in range(lattice.num_nodes)]
    index = torch.from_numpy(np.argwhere(grid))
    ij = torch.cat([index, torch.zeros(len(index), 1, dtype=index.dtype)], 1)
    nearest, _ = cKDTree(GRID.index_to_world(ij)[:, :2].double().numpy()).query(points)
    return (nearest < AGENT_RADIUS).reshape(lattice.shape)


class TestIncrementalUpdates:
    def test_updates_changing_few_or_many_columns_match_the_full_test(self):
        trav, rng = Traversability(), np.random.default_rng(0)
        obstacles, seen = empty(), empty()
        edges = [
            (0, 0),
            (319, 319),
            (0, 200),
            (317, 2),
            (160, 319),
        ]  # clipped at the lattice's edge
        for step in range(12):
            many = step % 4 == 3  # a quarter of the updates redo most cells: the full test
            for grid in (obstacles, seen):
                flips = rng.integers(0, 320, size=(3000 if many else rng.integers(1, 30), 2))
                grid[tuple(flips.T)] ^= True  # adds and removes
                grid[edges[step % len(edges)]] ^= True
            before, held = trav.free, trav.seen
            kept = held.copy()
            changed = trav.update(torch.from_numpy(obstacles), seen=seen)
            assert np.array_equal(trav.free, ~disk_reference(trav, obstacles)), step
            assert np.array_equal(trav.seen, disk_reference(trav, seen)), step
            assert changed == (not np.array_equal(trav.free, before)), step
            assert np.array_equal(held, kept), "a mask handed out before is never written"

    def test_column_updates_match_whole_grid_updates(self):
        """update_columns(touched columns) == update(the grids with those columns set)."""
        by_columns, whole, rng = Traversability(), Traversability(), np.random.default_rng(1)
        obstacles, seen = empty(), empty()
        for step in range(8):
            columns = np.unique(rng.integers(0, 320 * 320, size=3000 if step == 5 else 200))
            new_obstacles, new_seen = (rng.random(len(columns)) < p for p in (0.3, 0.8))
            obstacles.flat[columns], seen.flat[columns] = new_obstacles, new_seen
            before = by_columns.free
            changed = by_columns.update_columns(
                torch.from_numpy(columns), obstacles=new_obstacles, seen=new_seen
            )
            whole.update(obstacles, seen=seen)
            assert np.array_equal(by_columns.free, whole.free), step
            assert np.array_equal(by_columns.seen, whole.seen), step
            assert changed == (not np.array_equal(by_columns.free, before)), step
        assert not by_columns.update_columns(columns, obstacles=new_obstacles), "nothing new"

    def test_reset_clears_the_columns(self):
        trav, (i, j) = Traversability(), column(0.0, 0.25)
        trav.update_columns([i * 320 + j], obstacles=[True], seen=[True])
        assert not trav.is_free((0, 1)) and trav.is_seen((0, 1))
        trav.reset()
        assert trav.is_free((0, 1)) and not trav.is_seen((0, 1))


class TestValidation:
    @pytest.mark.parametrize(
        ("columns", "values", "message"),
        [
            ([0.5], [True], "1D integers"),
            ([[0]], [[True]], "1D integers"),
            ([320 * 320], [True], r"in \[0, 102400\)"),
            ([-1], [True], r"in \[0, 102400\)"),
            ([0, 1], [True], "one bool per column"),
            ([0], [1], "one bool per column"),
        ],
    )
    def test_bad_column_updates_are_refused(self, columns, values, message):
        trav = Traversability()
        with pytest.raises(ValueError, match=message):
            trav.update_columns(np.array(columns), obstacles=np.array(values))
        with pytest.raises(ValueError, match=message):  # valid seen, bad obstacles: neither
            trav.update_columns(np.array(columns), obstacles=np.array(values), seen=[True])
        assert trav.free.all() and not trav.seen.any(), "nothing was written"

    def test_a_grid_of_the_wrong_shape_is_refused(self):
        with pytest.raises(ValueError, match=r"x-y shape \(320, 320\)"):
            Traversability().update(np.zeros((64, 64), dtype=bool))

    def test_a_lattice_off_the_voxel_corners_is_refused(self):
        with pytest.raises(ValueError, match="voxel corners"):
            Traversability(step=0.27)
        with pytest.raises(ValueError, match="voxel corners"):
            Traversability(grid=VoxelGrid(lower=(-7.99, -8.0, 0.0)))
        with pytest.raises(ValueError, match="radius"):
            Traversability(radius=0.0)

    def test_the_free_mask_is_read_only(self):
        with pytest.raises(ValueError):
            Traversability().free[0, 0] = False


def _scipy_graph(trav: Traversability) -> csr_matrix:
    """The moves between free cells built with scipy from masks: the compiled graph's reference."""
    free = trav._free
    nodes = np.arange(trav.lattice.num_nodes).reshape(trav.lattice.shape)
    along_u = free[:-1] & free[1:] & ~trav._blocked_u
    along_v = free[:, :-1] & free[:, 1:] & ~trav._blocked_v
    tails = np.concatenate([nodes[:-1][along_u], nodes[:, :-1][along_v]])
    heads = np.concatenate([nodes[1:][along_u], nodes[:, 1:][along_v]])
    n = trav.lattice.num_nodes
    return coo_matrix((np.ones(len(tails)), (tails, heads)), shape=(n, n)).tocsr()


def test_compiled_graph_equals_scipy_construction():
    trav, rng = Traversability(), np.random.default_rng(0)
    for _ in range(10):
        trav._free = rng.random(trav.lattice.shape) < 0.8
        trav._blocked_u = rng.random(trav._blocked_u.shape) < 0.05
        trav._blocked_v = rng.random(trav._blocked_v.shape) < 0.05
        compiled, reference = trav._build_graph(), _scipy_graph(trav)
        assert compiled.nnz > 4000
        for name in ("indptr", "indices", "data"):
            assert np.array_equal(getattr(compiled, name), getattr(reference, name)), name
