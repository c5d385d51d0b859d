"""Hand-drawn rooms on an 8 x 8 lattice for the search-policy tests."""

from __future__ import annotations

import numpy as np
import pytest

from mass_rl.mapping import VoxelGrid
from mass_rl.navigation import LatticePose, Traversability

# x, y in [0, 2) m: lattice cells (0..7, 0..7), and array index == cell.
GRID = VoxelGrid(lower=(0.0, 0.0, -0.125), shape=(40, 40, 64))


def _columns(cells) -> np.ndarray:
    """Columns with the voxel just beyond each cell's point: only that cell's disk holds it."""
    grid = np.zeros(GRID.shape[:2], dtype=bool)
    for u, v in cells:
        grid[5 * u, 5 * v] = True
    return grid


def _room(*rows: str) -> Traversability:
    """Row u, column v of the drawing is cell (u, v): '#' obstacle, '.' seen floor, '?' unseen."""
    assert len(rows) == 8 and all(len(row) == 8 for row in rows), "draw 8 rows of 8 cells"
    marks = {(u, v): mark for u, row in enumerate(rows) for v, mark in enumerate(row)}
    trav = Traversability(grid=GRID)
    trav.update(
        _columns(c for c, m in marks.items() if m == "#"),
        seen=_columns(c for c, m in marks.items() if m in "#."),
    )
    return trav


def _at(cell, yaw_index: int = 0) -> LatticePose:
    """A standing, level pose on ``cell``."""
    return LatticePose(tuple(cell), yaw_index, 1, True)


@pytest.fixture
def room():
    return _room


@pytest.fixture
def at():
    return _at


@pytest.fixture
def open_room() -> Traversability:
    return _room(*["." * 8] * 8)
