"""From cells of the top-down map to lattice cells, and goals drawn from a categorical over them.

``SemanticVoxelMap.top_down(cell_size=s)`` cell ``(i, j)`` is the square
``lower + [i, i + 1) * s`` along x (likewise y, with ``lower`` the voxel
grid's x-y corner); lattice cell ``(u, v)`` is the *point* ``(u, v) * step``
(:mod:`~mass_rl.navigation.lattice`). A square's lattice cell is the lattice
point nearest its centre; a square one lattice step wide has its centre
midway between four points, and then the lower corner is taken: with the
default grid and ``s = 0.25``, top-down cell ``(u + 32, v + 32)`` is lattice
cell ``(u, v)``, so top-down indices equal the lattice's array indices. Back
the other way, a lattice point belongs to the square that holds it (squares
are half-open), which inverts the first map whenever ``s <= step``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from envs.scenes.layout import GRID_STEP
from mass_rl.mapping import VoxelGrid
from mass_rl.navigation import Cell, Lattice

__all__ = ["TopDownCells"]

_EPS = 1e-6  # absorbs float error in the cell arithmetic, far below any cell size


@dataclass(frozen=True)
class TopDownCells:
    """The cells of a top-down map and their lattice cells.

    Args:
        grid: the voxel grid of the map.
        cell_size: the ``cell_size`` given to ``SemanticVoxelMap.top_down``, metres.
        step: the lattice spacing, metres.

    Raises:
        ValueError: for a cell smaller than a voxel, or a non-positive step.

    Examples:
        >>> cells = TopDownCells()
        >>> cells.shape, cells.to_cell((32, 32)), cells.to_cell((40, 30)), cells.to_index((8, -2))
        ((64, 64), (0, 0), (8, -2), (40, 30))
        >>> fine = TopDownCells(cell_size=0.05)  # voxel resolution: the nearest lattice point
        >>> fine.to_cell((164, 165)), fine.to_index((1, 1))
        ((1, 1), (165, 165))
    """

    grid: VoxelGrid = VoxelGrid()
    cell_size: float = GRID_STEP
    step: float = GRID_STEP

    def __post_init__(self) -> None:
        if not (math.isfinite(self.cell_size) and self.cell_size >= self.grid.voxel_size):
            raise ValueError(
                f"cell_size must be >= the grid's voxel_size={self.grid.voxel_size} metres,"
                f" got {self.cell_size!r}"
            )
        if not (math.isfinite(self.step) and self.step > 0):
            raise ValueError(f"step must be a positive number of metres, got {self.step!r}")

    @property
    def shape(self) -> tuple[int, int]:
        """Cells along x and y: the last two axes of ``top_down(cell_size=...)``."""
        extent = [n * self.grid.voxel_size for n in self.grid.shape[:2]]
        return tuple(math.ceil(e / self.cell_size - _EPS) for e in extent)

    @property
    def lattice(self) -> Lattice:
        """The lattice covering the grid (that of a ``Traversability`` on the same grid)."""
        return Lattice.covering(self.grid, step=self.step)

    def to_cell(self, index: tuple[int, int]) -> Cell:
        """The lattice cell of top-down cell ``index`` (nearest its centre, ties to the lower).

        Args:
            index: ``(i, j)`` into the map's last two axes.

        Returns:
            The cell ``(u, v)``; off the lattice for a last row or column of
            squares that sticks out of the grid's extent.

        Raises:
            ValueError: for an index off the map.
        """
        i, j = (int(n) for n in index)
        if not (0 <= i < self.shape[0] and 0 <= j < self.shape[1]):
            raise ValueError(f"index {tuple(index)} is off the top-down map of shape {self.shape}")
        return int(self._lattice_coords(0)[i]), int(self._lattice_coords(1)[j])

    def points(self) -> np.ndarray:
        """float ``(*shape, 2)``: the x-y position (metres) of each top-down cell's lattice cell.

        Examples:
            >>> TopDownCells().points()[33, 30].tolist()
            [0.25, -0.5]
        """
        x, y = (self._lattice_coords(axis) * self.step for axis in (0, 1))
        return np.stack(np.meshgrid(x, y, indexing="ij"), axis=-1)

    def to_index(self, cell: Cell) -> tuple[int, int]:
        """The top-down cell that holds lattice cell ``cell``'s point.

        Args:
            cell: ``(u, v)``.

        Returns:
            ``(i, j)`` into the map's last two axes.

        Raises:
            ValueError: for a cell whose point lies off the map.
        """
        index = tuple(
            math.floor((c * self.step - lo) / self.cell_size + _EPS)
            for c, lo in zip(cell, self.grid.lower[:2], strict=True)
        )
        if not all(0 <= n < size for n, size in zip(index, self.shape, strict=True)):
            raise ValueError(f"cell {tuple(cell)} lies off the top-down map of shape {self.shape}")
        return index

    def sample(
        self,
        probs: torch.Tensor | np.ndarray,
        *,
        rng: np.random.Generator,
        allowed: np.ndarray | None = None,
    ) -> Cell | None:
        """Draw a top-down cell from a categorical and return its lattice cell.

        Args:
            probs: ``shape`` non-negative weights over top-down cells (a softmax,
                or any unnormalised weights; they are normalised here).
            rng: keyword-only; the policy's generator.
            allowed: keyword-only; bool ``lattice.shape``, the lattice cells that may
                be goals (e.g. ``SearchContext.reachable``); the weight of a cell
                whose lattice cell is not allowed, or off the lattice, becomes 0.

        Returns:
            The drawn cell, or ``None`` when no allowed cell has weight.

        Raises:
            ValueError: for weights of the wrong shape, negative or not finite,
                or an ``allowed`` mask of the wrong shape.

        Examples:
            >>> cells, weights = TopDownCells(), np.zeros((64, 64))
            >>> weights[40, 30] = weights[10, 10] = 1.0
            >>> allowed = np.zeros((64, 64), dtype=bool)
            >>> allowed[8 + 32, -2 + 32] = True  # only lattice cell (8, -2)
            >>> cells.sample(weights, rng=np.random.default_rng(0), allowed=allowed)
            (8, -2)
        """
        if isinstance(probs, torch.Tensor):
            probs = probs.detach().cpu().numpy()
        weights = np.asarray(probs, dtype=np.float64)
        if weights.shape != self.shape:
            raise ValueError(
                f"probs must have the top-down shape {self.shape}, got {weights.shape}"
            )
        if not (np.isfinite(weights).all() and (weights >= 0).all()):
            raise ValueError("probs must be finite and non-negative (softmax the logits first)")
        if allowed is not None:
            weights = weights * self._allowed(allowed)
        total = weights.sum()
        if not total > 0:
            return None
        flat = rng.choice(weights.size, p=(weights / total).ravel())
        return self.to_cell(np.unravel_index(flat, self.shape))

    def _lattice_coords(self, axis: int) -> np.ndarray:
        """Per top-down row (axis 0) or column (axis 1): its lattice coordinate ``u`` or ``v``."""
        centres = self.grid.lower[axis] + (np.arange(self.shape[axis]) + 0.5) * self.cell_size
        # ceil(t - 0.5) rounds to the nearest integer with halves going down (to the lower corner).
        return np.ceil(centres / self.step - 0.5 - _EPS).astype(np.int64)

    def _allowed(self, allowed: np.ndarray) -> np.ndarray:
        """``allowed`` (lattice shape) taken to the top-down cells; False off the lattice."""
        lattice = self.lattice
        allowed = np.asarray(allowed, dtype=bool)
        if allowed.shape != lattice.shape:
            raise ValueError(
                f"allowed must have the lattice shape {lattice.shape}, got {allowed.shape}"
            )
        rows, cols = (self._lattice_coords(axis) + lattice.origin[axis] for axis in (0, 1))
        inside = ((rows >= 0) & (rows < lattice.shape[0]))[:, None]
        inside = inside & ((cols >= 0) & (cols < lattice.shape[1]))[None, :]
        picked = allowed[
            np.ix_(rows.clip(0, lattice.shape[0] - 1), cols.clip(0, lattice.shape[1] - 1))
        ]
        return inside & picked
