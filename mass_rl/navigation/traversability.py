"""Which lattice cells the agent may stand on, and which moves between them are known to fail.

How a cell is read from the map: the simulator deems a position free when
a disk of ``AGENT_RADIUS`` around it touches no furniture footprint
(``envs.scenes.layout.free_floor``); here a cell is blocked when the
*centre* of an obstacle voxel lies strictly inside that disk around the
cell's point. The point is a voxel corner (see
:mod:`~mass_rl.navigation.lattice`), so the 0.2 m disk holds the centres of
the 8 x 8 voxels around it less the four corner ones. A voxel centre is the
map's best estimate of where its surface lies (off by at most half a voxel
either way). Taking whole voxels as solid instead would be conservative and
close every gap with less than a voxel to spare; on three mapped rooms the
centre rule matched the simulator's free cells on 754, 613 and 317 of 768,
621 and 360 cells, against 752, 610 and 314. The remaining errors are
mostly pickupables lying on the floor (the simulator lets the agent walk
through them; the map counts them as obstacles) and spots the mapping walk
never saw. An optimistic error costs one failed move, which then blocks the
edge.

Obstacles come from a bool grid at voxel resolution, e.g.
``SemanticVoxelMap.obstacles()``: voxels in a height band from just above
the floor to above the camera. Space never seen holds no voxel and is free
(optimistic); it is corrected as the map fills in. Two kinds of evidence
from acting override the map: a failed move blocks that lattice edge (both
ways) until :meth:`Traversability.reset`, and a cell the agent has stood on
is free.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from scipy.sparse import csr_matrix

from envs.scenes.layout import AGENT_RADIUS, GRID_STEP
from mass_rl.mapping import VoxelGrid
from mass_rl.navigation.kernels import lattice_graph, write_columns
from mass_rl.navigation.lattice import Cell, Lattice

__all__ = ["Traversability"]


class Traversability:
    """The free lattice cells and traversable edges, from obstacles and failed moves.

    :attr:`version` increases whenever the free cells or the blocked edges
    change, so a planner can cache its searches until it does.

    Args:
        grid: keyword-only; the voxel grid of the obstacle grids (default :class:`VoxelGrid`);
            its x-y corner must be a whole number of voxels from the start
            and the lattice step a whole number of voxels.
        radius: keyword-only; the agent's radius, metres.
        step: keyword-only; the lattice spacing, metres.

    Raises:
        ValueError: for a non-positive radius, or a grid the lattice does not align with.

    Examples:
        >>> trav = Traversability()
        >>> obstacles = torch.zeros(320, 320, dtype=torch.bool)
        >>> obstacles[164, 160] = True  # a voxel centred 0.225 m ahead of the start
        >>> trav.update(obstacles)
        True
        >>> trav.is_free((0, 0)), trav.is_free((1, 0))
        (True, False)
        >>> trav.mark_blocked((0, 0), (0, 1))
        >>> trav.graph().nnz  # 2 * 64 * 63 undirected edges, less 4 at (1, 0) and the blocked one
        8059
    """

    def __init__(
        self,
        *,
        grid: VoxelGrid | None = None,
        radius: float = AGENT_RADIUS,
        step: float = GRID_STEP,
    ):
        self.grid = grid if grid is not None else VoxelGrid()
        if not (math.isfinite(radius) and radius > 0):
            raise ValueError(f"radius must be a positive number of metres, got {radius!r}")
        self.lattice = Lattice.covering(self.grid, step=step)
        self.radius = float(radius)
        voxel = self.grid.voxel_size
        stride, corner = step / voxel, [-lo / voxel for lo in self.grid.lower[:2]]
        if not all(abs(n - round(n)) < 1e-6 for n in (stride, *corner)):
            raise ValueError(
                f"the lattice must sit on voxel corners: step={step} and the grid's x-y corner"
                f" {self.grid.lower[:2]} must be whole multiples of voxel_size={voxel}"
            )
        # The voxel corner index of each lattice row and column.
        self._rows, self._cols = (
            round(corner[axis]) + round(stride) * (np.arange(n) - self.lattice.origin[axis])
            for axis, n in enumerate(self.lattice.shape)
        )
        self._footprint = _disk_footprint(radius / voxel)
        self._stride = round(stride)
        half = len(self._footprint) // 2
        # The footprint's offsets as flat steps in the padded grid of _in_disk, for _in_disk_at.
        dr, dc = (np.argwhere(self._footprint) - half).T
        self._padded_steps = (dr * (self.grid.shape[1] + 2 * half) + dc).astype(np.int64)
        # The voxel corner of lattice cell (0, 0), for the compiled column writes.
        self._corner = np.array([self._rows[0], self._cols[0]], np.int64)
        self.version = 0
        self.reset()

    def reset(self) -> None:
        """Forget the obstacles, the blocked edges and the visited cells (a new episode)."""
        shape = self.lattice.shape
        # The obstacle and seen grids so far, padded by the footprint's half width (the disk
        # tests read past the edges), and their disk tests (_in_disk of each).
        half = len(self._footprint) // 2
        self._padded_obstacles = np.zeros(np.add(self.grid.shape[:2], 2 * half), dtype=bool)
        self._padded_seen = np.zeros_like(self._padded_obstacles)
        self._map_blocked = np.zeros(shape, dtype=bool)
        self._seen = np.zeros(shape, dtype=bool)
        self._visited = np.zeros(shape, dtype=bool)
        # Edge (a, b)-(a + 1, b) is _blocked_u[a, b]; edge (a, b)-(a, b + 1) is _blocked_v[a, b].
        self._blocked_u = np.zeros((shape[0] - 1, shape[1]), dtype=bool)
        self._blocked_v = np.zeros((shape[0], shape[1] - 1), dtype=bool)
        self._free = np.ones(shape, dtype=bool)
        self._graph: csr_matrix | None = None
        self.version += 1

    # -- evidence --------------------------------------------------------------------------------
    def update(
        self, obstacles: torch.Tensor | np.ndarray, *, seen: torch.Tensor | np.ndarray | None = None
    ) -> bool:
        """Take a new obstacle grid (it replaces the previous one).

        Only the cells near columns that differ from the previous grids are
        tested again, so an update that changes a few columns is cheap.

        Args:
            obstacles: bool ``(X, Y)`` of the grid's x-y shape, True where a
                voxel column holds an obstacle (``SemanticVoxelMap.obstacles()``).
            seen: keyword-only; bool ``(X, Y)``, True where a column holds any
                observed voxel, floor included (``obstacles()`` over the whole
                height); cells with a seen column in their disk are
                :meth:`is_seen`. ``None`` keeps the previous one.

        Returns:
            Whether the free cells changed.

        Raises:
            ValueError: for a grid of the wrong shape.
        """
        grid = self._checked(obstacles, "obstacles")
        if seen is not None:
            seen = self._checked(seen, "seen")
            self._seen = self._write(self._padded_seen, seen.ravel(), self._seen)
        self._map_blocked = self._write(self._padded_obstacles, grid.ravel(), self._map_blocked)
        return self._refresh()

    def update_columns(
        self,
        columns: torch.Tensor | np.ndarray,
        *,
        obstacles: torch.Tensor | np.ndarray,
        seen: torch.Tensor | np.ndarray | None = None,
    ) -> bool:
        """Set some columns of the obstacle (and seen) grid; the others stay as they were.

        The cheap form of :meth:`update` for a caller that knows which columns
        may have changed, e.g. ``SemanticVoxelMap.touched_columns()``: it
        costs the given columns, not the whole grid. After :meth:`reset`
        every column is clear and unseen.

        Args:
            columns: 1D flat column indices ``i * Y + j`` of the voxel grid's x-y plane.
            obstacles: keyword-only; bool, one per column (``SemanticVoxelMap.obstacles(
                columns=columns)``).
            seen: keyword-only; bool, one per column (``seen_columns(columns=columns)``);
                ``None`` leaves the seen grid as it is.

        Returns:
            Whether the free cells changed.

        Raises:
            ValueError: for columns that are not 1D integers in ``[0, X * Y)``, or
                values not one bool per column.

        Examples:
            >>> trav = Traversability()
            >>> trav.update_columns([164 * 320 + 160], obstacles=[True])
            True
            >>> trav.is_free((1, 0))
            False
        """
        columns = self._checked_columns(columns)
        values = self._column_values(obstacles, columns, "obstacles")
        if seen is not None:
            seen = self._column_values(seen, columns, "seen")
            self._seen = self._write_columns(self._padded_seen, seen, columns, self._seen)
        self._map_blocked = self._write_columns(
            self._padded_obstacles, values, columns, self._map_blocked
        )
        return self._refresh()

    def mark_blocked(self, cell: Cell, neighbour: Cell) -> None:
        """Record that the move between two neighbouring cells failed (blocks both ways).

        Raises:
            ValueError: if the cells are not 4-neighbours on the lattice.
        """
        edges, at = self._edge(cell, neighbour)
        if not edges[at]:
            edges[at] = True
            self._changed()

    def mark_visited(self, cell: Cell) -> None:
        """Record that the agent stood on ``cell``: it is free whatever the map says.

        Raises:
            ValueError: if ``cell`` is off the lattice.
        """
        at = self._index(cell)
        if not self._visited[at]:
            self._visited[at] = True
            self._refresh()

    # -- queries ---------------------------------------------------------------------------------
    @property
    def free(self) -> np.ndarray:
        """Read-only bool ``lattice.shape``: the cells the agent may stand on."""
        view = self._free.view()
        view.flags.writeable = False
        return view

    @property
    def seen(self) -> np.ndarray:
        """Read-only bool ``lattice.shape``: the cells :meth:`is_seen` is True for."""
        view = self._seen.view()
        view.flags.writeable = False
        return view

    def is_free(self, cell: Cell) -> bool:
        """Whether the agent may stand on ``cell`` (False off the lattice)."""
        return self.lattice.contains(cell) and bool(self._free[self.lattice.index(cell)])

    def is_seen(self, cell: Cell) -> bool:
        """Whether the map has seen anything (floor or obstacle) in ``cell``'s disk."""
        return self.lattice.contains(cell) and bool(self._seen[self.lattice.index(cell)])

    def is_blocked(self, cell: Cell, neighbour: Cell) -> bool:
        """Whether a failed move blocked the edge between two 4-neighbouring cells.

        Raises:
            ValueError: if the cells are not 4-neighbours on the lattice.
        """
        edges, at = self._edge(cell, neighbour)
        return bool(edges[at])

    def graph(self) -> csr_matrix:
        """The 4-connected graph of traversable moves: unit edges between free cells.

        Returns:
            ``(N, N)`` sparse matrix over :meth:`Lattice.node` numbers, each
            undirected edge stored once (search it with ``directed=False``);
            rebuilt only after a change.
        """
        if self._graph is None:
            self._graph = self._build_graph()
        return self._graph

    # -- internals -------------------------------------------------------------------------------
    def _index(self, cell: Cell) -> tuple[int, int]:
        self.lattice.node(cell)  # validates
        return self.lattice.index(cell)

    def _checked(self, grid: torch.Tensor | np.ndarray, name: str) -> np.ndarray:
        grid = _as_numpy(grid)
        if grid.shape != self.grid.shape[:2]:
            raise ValueError(
                f"{name} must have the voxel grid's x-y shape {self.grid.shape[:2]}"
                f" (SemanticVoxelMap.obstacles() with cell_size=None), got {grid.shape}"
            )
        return grid

    def _checked_columns(self, columns: torch.Tensor | np.ndarray) -> np.ndarray:
        columns = _as_numpy(columns, dtype=None)
        size = self.grid.shape[0] * self.grid.shape[1]
        if columns.ndim != 1 or columns.dtype.kind not in "iu":
            raise ValueError(f"columns must be 1D integers, got {columns.dtype} {columns.shape}")
        if len(columns) and not (0 <= columns.min() and columns.max() < size):
            raise ValueError(f"columns must be flat column indices in [0, {size})")
        return columns

    @staticmethod
    def _column_values(
        values: torch.Tensor | np.ndarray, columns: np.ndarray, name: str
    ) -> np.ndarray:
        values = _as_numpy(values, dtype=None)
        if values.dtype != bool or values.shape != columns.shape:
            raise ValueError(
                f"{name} must be one bool per column, shape {columns.shape};"
                f" got {values.dtype} {values.shape}"
            )
        return values

    def _write(self, padded: np.ndarray, values: np.ndarray, hits: np.ndarray) -> np.ndarray:
        """Write a whole grid's ``values`` into a padded grid; its disk test after.

        Returns ``_in_disk`` of the new grid, given ``hits``, that of the old one: only the
        cells near changed columns are redone, in a new array whenever something changed
        (``hits`` is never written: views of it may have been handed out).
        """
        half, ny = len(self._footprint) // 2, self.grid.shape[1]
        interior = padded[half:-half, half:-half]
        changed = np.flatnonzero(values != interior.ravel())
        if not len(changed):
            return hits
        interior[np.divmod(changed, ny)] = values[changed]
        cells = self._cells_near(changed)
        # Gathering the footprint cell by cell costs about 3x the full test's strided ORs
        # per cell: beyond a quarter of the cells the full test is cheaper.
        if len(cells) > hits.size // 4:
            return self._in_disk(padded)
        hits = hits.copy()
        hits.flat[cells] = self._in_disk_at(padded, cells)
        return hits

    def _write_columns(
        self, padded: np.ndarray, values: np.ndarray, columns: np.ndarray, hits: np.ndarray
    ) -> np.ndarray:
        """:meth:`_write` of some columns only, in one compiled pass."""
        return write_columns(
            padded,
            len(self._footprint) // 2,
            columns.astype(np.int64, copy=False),
            values,
            self.grid.shape[1],
            self._corner,
            self._stride,
            np.array(self.lattice.shape, np.int64),
            self._padded_steps,
            hits,
        )

    def _in_disk(self, padded: np.ndarray) -> np.ndarray:
        """Per cell: whether any True column of a padded grid has its centre in the cell's disk."""
        # Only the lattice points are read, so instead of correlating the whole grid with
        # the footprint, OR one strided view of the grid per footprint offset: each is
        # the grid read at every lattice point shifted by that offset (~50 views of
        # 64 x 64, ~20x less work than the full correlation).
        half = len(self._footprint) // 2
        (r0, c0), (nr, nc) = (self._rows[0] + half, self._cols[0] + half), self.lattice.shape
        stride = self._stride
        hits = np.zeros(self.lattice.shape, dtype=bool)
        for dr, dc in np.argwhere(self._footprint) - half:
            rows = slice(r0 + dr, r0 + dr + stride * (nr - 1) + 1, stride)
            hits |= padded[rows, c0 + dc : c0 + dc + stride * (nc - 1) + 1 : stride]
        return hits

    def _cells_near(self, columns: np.ndarray) -> np.ndarray:
        """Flat lattice cells whose disk may hold one of the flat ``columns`` (a superset)."""
        half, (nr, nc) = len(self._footprint) // 2, self.lattice.shape
        i, j = np.divmod(columns, self.grid.shape[1])
        rows = _lattice_near(i, self._rows[0], self._stride, half, nr)
        cols = _lattice_near(j, self._cols[0], self._stride, half, nc)
        return np.unique(rows[:, :, None] * nc + cols[:, None, :])

    def _in_disk_at(self, padded: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """``_in_disk(padded)`` at the flat lattice ``cells`` only."""
        half = len(self._footprint) // 2
        a, b = np.divmod(cells, self.lattice.shape[1])
        corners = (self._rows[a] + half) * padded.shape[1] + self._cols[b] + half
        return padded.ravel()[corners[:, None] + self._padded_steps].any(1)

    def _edge(self, cell: Cell, neighbour: Cell) -> tuple[np.ndarray, tuple[int, int]]:
        """The blocked-edge array and index of the edge between two 4-neighbours."""
        (a0, b0), (a1, b1) = self._index(cell), self._index(neighbour)
        if abs(a1 - a0) + abs(b1 - b0) != 1:
            raise ValueError(f"cells {tuple(cell)} and {tuple(neighbour)} are not 4-neighbours")
        if a0 != a1:
            return self._blocked_u, (min(a0, a1), b0)
        return self._blocked_v, (a0, min(b0, b1))

    def _refresh(self) -> bool:
        """Recompute the free cells; bump the version if they changed."""
        free = ~self._map_blocked | self._visited
        if np.array_equal(free, self._free):
            return False
        self._free = free
        self._changed()
        return True

    def _changed(self) -> None:
        self._graph = None
        self.version += 1

    def _build_graph(self) -> csr_matrix:
        indptr, indices = lattice_graph(self._free, self._blocked_u, self._blocked_v)
        n = self.lattice.num_nodes
        return csr_matrix((np.ones(len(indices)), indices, indptr), shape=(n, n))


def _disk_footprint(radius: float) -> np.ndarray:
    """Bool ``(2M, 2M)``: voxels at offsets ``[-M, M)`` from a corner, centre within ``radius``.

    Args:
        radius: in voxel edges.
    """
    half = math.ceil(radius + 0.5)
    centres = np.abs(np.arange(-half, half) + 0.5)  # corner to voxel centre, per axis
    return centres[:, None] ** 2 + centres[None, :] ** 2 < radius**2


def _lattice_near(index: np.ndarray, first: int, stride: int, half: int, n: int) -> np.ndarray:
    """``(T, K)``: per voxel ``index`` on one axis, the lattice lines whose footprint may hold it.

    Voxel i lies in the footprint ``[-half, half)`` of lattice line a (at voxel corner
    ``first + stride * a``) iff ``i - half < first + stride * a <= i + half``: at most
    ``K = ceil(2 * half / stride)`` consecutive lines, the last one ``top``. Lines off
    the lattice are clipped to its edge (a superset is fine: those cells are redone).
    """
    top = (index + half - first) // stride
    return (top[:, None] - np.arange(-(-2 * half // stride))).clip(0, n - 1)


def _as_numpy(array: torch.Tensor | np.ndarray, dtype: type | None = bool) -> np.ndarray:
    if isinstance(array, torch.Tensor):
        array = array.detach().cpu().numpy()
    return np.asarray(array, dtype=dtype)
