"""TopDownCells: top-down map cells <-> lattice cells, and draws from a categorical."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mass_rl.mapping import SemanticVoxelMap, VoxelGrid
from mass_rl.navigation import Lattice
from mass_rl.search import TopDownCells

CELLS = TopDownCells()


@pytest.mark.parametrize(
    ("index", "cell"),
    [((32, 32), (0, 0)), ((0, 0), (-32, -32)), ((63, 40), (31, 8)), ((33, 31), (1, -1))],
)
def test_known_cells_of_the_default_grid(index, cell):
    assert CELLS.to_cell(index) == cell
    assert CELLS.to_index(cell) == index


def test_a_lattice_cell_is_the_lower_corner_of_its_top_down_cell():
    lattice = CELLS.lattice
    for i, j in [(0, 0), (10, 50), (63, 63)]:
        corner = np.add(VoxelGrid().lower[:2], np.multiply((i, j), CELLS.cell_size))
        assert lattice.position(CELLS.to_cell((i, j))) == pytest.approx(tuple(corner))
        assert lattice.index(CELLS.to_cell((i, j))) == (i, j), "top-down index = lattice index"


def test_the_cell_a_map_voxel_lands_in_maps_to_its_lower_corner():
    vmap = SemanticVoxelMap(num_classes=3)
    k = torch.tensor([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1]])
    # One pixel, 1 m ahead of a camera at (-0.7, -0.2): a voxel at about (0.3, -0.2, 0.5).
    vmap.update(
        torch.ones(1, 1),
        k,
        torch.tensor([-0.7, -0.2, 0.5, 0.0, 0.0]),
        class_index=torch.full((1, 1), 2, dtype=torch.int64),
    )
    [index] = (vmap.top_down(cell_size=0.25)[2] > 0).nonzero().tolist()
    assert CELLS.to_cell(index) == (1, -1)  # the square [0.25, 0.5) x [-0.25, 0)


def test_finer_cells_go_to_the_nearest_lattice_point_halves_down():
    fine = TopDownCells(cell_size=0.05)
    assert fine.shape == (320, 320)
    # Centres at x = 0.025, 0.125 (a tie between 0 and 0.25), 0.175 and 0.275 m.
    assert [fine.to_cell((i, 160))[0] for i in (160, 162, 163, 165)] == [0, 0, 1, 1]


@pytest.mark.parametrize("cell_size", [0.05, 0.25])
def test_lattice_to_top_down_and_back_is_the_identity(cell_size):
    cells = TopDownCells(cell_size=cell_size)
    lattice = cells.lattice
    for node in range(0, lattice.num_nodes, 7):
        cell = lattice.cell(node)
        assert cells.to_cell(cells.to_index(cell)) == cell


def test_cells_off_the_map_are_refused():
    with pytest.raises(ValueError, match="off the top-down map"):
        CELLS.to_cell((64, 0))
    with pytest.raises(ValueError, match="off the top-down map"):
        CELLS.to_index((32, 0))
    with pytest.raises(ValueError, match="cell_size must be >="):
        TopDownCells(cell_size=0.01)


def test_sampling_follows_the_weights_the_mask_and_the_seed():
    weights = torch.zeros(64, 64)
    weights[40, 30], weights[10, 10] = 3.0, 1.0
    draws = [CELLS.sample(weights, rng=np.random.default_rng(seed)) for seed in range(200)]
    assert set(draws) == {(8, -2), (-22, -22)}
    assert 0.65 < draws.count((8, -2)) / len(draws) < 0.85  # 3 : 1
    assert draws == [CELLS.sample(weights, rng=np.random.default_rng(s)) for s in range(200)]
    only = np.zeros(CELLS.lattice.shape, dtype=bool)
    only[CELLS.lattice.index((-22, -22))] = True
    assert CELLS.sample(weights, rng=np.random.default_rng(0), allowed=only) == (-22, -22)
    assert CELLS.sample(weights, rng=np.random.default_rng(0), allowed=np.zeros_like(only)) is None


def test_cells_nearest_a_point_off_the_lattice_are_never_allowed():
    grid = VoxelGrid(lower=(0.0, 0.0, -0.125), shape=(40, 40, 64))  # lattice cells (0..7, 0..7)
    odd = TopDownCells(grid=grid, cell_size=0.3)  # 7 x 7 squares; the last centre, 1.95 m, is u = 8
    assert odd.lattice == Lattice((8, 8), (0, 0)) and odd.to_cell((6, 0)) == (8, 1)
    weights = np.zeros(odd.shape)
    weights[6] = 1.0
    everywhere = np.ones(odd.lattice.shape, dtype=bool)
    assert odd.sample(weights, rng=np.random.default_rng(0))[0] == 8
    assert odd.sample(weights, rng=np.random.default_rng(0), allowed=everywhere) is None


@pytest.mark.parametrize(
    ("weights", "allowed", "match"),
    [
        (np.ones((64, 63)), None, "top-down shape"),
        (-np.ones((64, 64)), None, "non-negative"),
        (np.full((64, 64), np.nan), None, "finite"),
        (np.ones((64, 64)), np.ones((8, 8), dtype=bool), "lattice shape"),
    ],
)
def test_bad_weights_or_masks_are_refused(weights, allowed, match):
    with pytest.raises(ValueError, match=match):
        CELLS.sample(weights, rng=np.random.default_rng(0), allowed=allowed)
