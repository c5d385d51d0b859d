"""The navigation lattice: cells 0.25 m apart around the episode start, and the agent's pose on it.

A *cell* is a pair of integers ``(u, v)``: the lattice point at ``(u * step,
v * step)`` metres in the agent's relative frame (docs/design.md), so the episode
start is cell ``(0, 0)``. Cells are the agent's possible positions (RoomR
moves are one step of 0.25 m), not areas: in a :class:`~mass_rl.mapping.VoxelGrid`
whose corner is a whole number of voxels from the start, every lattice
point lies on a voxel *corner* (0.25 m = 5 voxels of 0.05 m). Likewise the
cells of ``SemanticVoxelMap.top_down(cell_size=0.25)`` are squares between
lattice points: lattice cell ``(u, v)`` is the lower corner of top-down cell
``(u + 32, v + 32)`` of the default grid, not its centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from envs.scenes.layout import GRID_STEP
from envs.sim.world import CAMERA_HEIGHTS, PITCHES
from mass_rl.mapping import VoxelGrid

__all__ = ["Cell", "Lattice", "LatticePose"]

Cell = tuple[int, int]

# A pose's z is the camera height: above the midpoint the agent is standing.
_STANDING_ABOVE = (CAMERA_HEIGHTS[True] + CAMERA_HEIGHTS[False]) / 2


@dataclass(frozen=True)
class Lattice:
    """A rectangle of lattice cells and their node numbers in the planner's graph.

    Args:
        shape: cells along x and y.
        origin: array index of cell ``(0, 0)``; array index ``(a, b)`` holds
            cell ``(a - origin[0], b - origin[1])``.
        step: distance between neighbouring cells, metres.

    Raises:
        ValueError: for a non-positive shape or step.

    Examples:
        >>> lattice = Lattice.covering(VoxelGrid())
        >>> lattice.shape, lattice.origin
        ((64, 64), (32, 32))
        >>> lattice.node((0, 0)), lattice.cell(lattice.node((-3, 5)))
        (2080, (-3, 5))
    """

    shape: tuple[int, int]
    origin: tuple[int, int]
    step: float = GRID_STEP

    def __post_init__(self) -> None:
        if len(self.shape) != 2 or not all(isinstance(n, int) and n > 0 for n in self.shape):
            raise ValueError(f"shape must be 2 positive ints, got {self.shape!r}")
        if not (math.isfinite(self.step) and self.step > 0):
            raise ValueError(f"step must be a positive number of metres, got {self.step!r}")

    @classmethod
    def covering(cls, grid: VoxelGrid, *, step: float = GRID_STEP) -> Lattice:
        """The cells whose points lie inside ``grid``'s x-y extent ``[lower, upper)``.

        Args:
            grid: the voxel grid of the map.
            step: lattice spacing, metres.

        Returns:
            The lattice.

        Raises:
            ValueError: if the grid does not contain the episode start ``(0, 0)``.

        Examples:
            >>> grid = VoxelGrid(lower=(-1.0, -2.0, 0.0), shape=(40, 80, 10))
            >>> Lattice.covering(grid).shape, Lattice.covering(grid).origin
            ((8, 16), (4, 8))
        """
        lower, upper = grid.lower[:2], grid.upper[:2]
        if not all(lo <= 0.0 < hi for lo, hi in zip(lower, upper, strict=True)):
            raise ValueError(
                f"the grid's x-y extent {lower} to {upper} must contain the episode start (0, 0)"
            )
        # 1e-9 absorbs float error: a point exactly on ``lower`` is inside, on ``upper`` outside.
        first = [math.ceil(lo / step - 1e-9) for lo in lower]
        last = [math.ceil(hi / step - 1e-9) - 1 for hi in upper]
        shape = tuple(b - a + 1 for a, b in zip(first, last, strict=True))
        return cls(shape, (-first[0], -first[1]), float(step))

    @property
    def num_nodes(self) -> int:
        """Cells in the lattice (nodes of the planner's graph)."""
        return self.shape[0] * self.shape[1]

    def contains(self, cell: Cell) -> bool:
        """Whether ``cell`` lies on the lattice."""
        a, b = self.index(cell)
        return 0 <= a < self.shape[0] and 0 <= b < self.shape[1]

    def index(self, cell: Cell) -> tuple[int, int]:
        """Array index ``(a, b)`` of ``cell`` (may lie outside the arrays; see :meth:`contains`)."""
        return int(cell[0]) + self.origin[0], int(cell[1]) + self.origin[1]

    def node(self, cell: Cell) -> int:
        """Graph node number of ``cell`` (C order over array indices).

        Raises:
            ValueError: if ``cell`` is off the lattice.
        """
        if not self.contains(cell):
            raise ValueError(
                f"cell {tuple(cell)} is off the lattice: u in [{-self.origin[0]},"
                f" {self.shape[0] - self.origin[0]}), v in [{-self.origin[1]},"
                f" {self.shape[1] - self.origin[1]})"
            )
        a, b = self.index(cell)
        return a * self.shape[1] + b

    def cell(self, node: int) -> Cell:
        """The cell of graph node ``node`` (inverse of :meth:`node`)."""
        a, b = divmod(int(node), self.shape[1])
        return a - self.origin[0], b - self.origin[1]

    def position(self, cell: Cell) -> tuple[float, float]:
        """Relative-frame ``(x, y)`` of ``cell``'s point, metres."""
        return cell[0] * self.step, cell[1] * self.step

    def cell_at(self, x: float, y: float) -> Cell:
        """The cell nearest to the relative-frame point ``(x, y)``."""
        return round(x / self.step), round(y / self.step)


@dataclass(frozen=True)
class LatticePose:
    """The agent's discrete pose: cell, heading, pitch and posture.

    Args:
        cell: the lattice cell.
        yaw_index: heading in quarter turns counter-clockwise from the start heading, 0..3.
        pitch_index: index into ``envs.sim.world.PITCHES`` (-30, 0, 30, 60 degrees;
            larger looks further down).
        standing: camera at the standing height (else crouching).

    Examples:
        >>> import math
        >>> pose = [0.5, -0.25, 0.9, math.pi, math.radians(30)]  # crouched, looking down
        >>> LatticePose.from_pose(pose, Lattice((8, 8), (4, 4)))
        LatticePose(cell=(2, -1), yaw_index=2, pitch_index=2, standing=False)
    """

    cell: Cell
    yaw_index: int
    pitch_index: int
    standing: bool

    @classmethod
    def from_pose(cls, pose, lattice: Lattice) -> LatticePose:
        """Snap an observed pose ``(x, y, z, yaw, pitch)`` to the nearest lattice pose.

        Args:
            pose: 5 numbers (numpy, torch or a sequence; extra leading size-1 axes are fine).
            lattice: the lattice whose spacing the position is rounded to.

        Returns:
            The pose with the nearest cell, quarter turn and pitch of ``PITCHES``.

        Raises:
            ValueError: if ``pose`` is not 5 finite numbers.
        """
        values = np.asarray(pose, dtype=np.float64).reshape(-1)
        if values.shape != (5,) or not np.isfinite(values).all():
            raise ValueError(f"pose must be 5 finite numbers (x, y, z, yaw, pitch), got {pose!r}")
        x, y, z, yaw, pitch = values.tolist()
        pitch_index = int(np.argmin(np.abs(np.asarray(PITCHES) - pitch)))
        return cls(
            lattice.cell_at(x, y), round(yaw / (math.pi / 2)) % 4, pitch_index, z > _STANDING_ABOVE
        )
