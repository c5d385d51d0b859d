"""Compiled CPU kernels (numba) of the per-step traversability update.

A frame changes a few hundred voxel columns; numpy's version of the update
(compare, scatter, find the lattice cells near the changed columns, redo
their disk tests) is a dozen calls whose fixed costs outweigh the work.
One loop does it here; ``Traversability`` keeps the numpy version as its
reference (the tests compare the two).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["lattice_graph", "write_columns"]


@numba.njit(cache=True, nogil=True)
def write_columns(padded, half, columns, values, ny, corner, stride, shape, steps, hits):
    """Write column values into a padded grid and redo the disk tests they may change.

    Args:
        padded: bool ``(X + 2 half, Y + 2 half)`` grid, C order; written in place.
        half: the padding (half the footprint's width).
        columns: int64 flat column indices ``i * Y + j``.
        values: bool, one per column.
        ny: Y.
        corner: int64 ``(row, column)`` voxel corner of lattice cell ``(0, 0)``.
        stride: voxels between lattice lines.
        shape: int64 lattice ``(rows, columns)``.
        steps: int64 flat offsets of the footprint's voxels in ``padded``.
        hits: bool lattice ``(rows, columns)`` disk tests of the grid before the write.

    Returns:
        ``hits`` itself when no column changed, else a new array with the cells
        near changed columns tested again.
    """
    width = padded.shape[1]
    flat = padded.reshape(-1)
    dirty = np.zeros(shape[0] * shape[1], np.bool_)
    lines = -(-2 * half // stride)  # lattice lines whose footprint may hold a voxel
    changed = False
    for c in range(len(columns)):
        i, j = columns[c] // ny, columns[c] % ny
        at = (i + half) * width + j + half
        if flat[at] == values[c]:
            continue
        flat[at], changed = values[c], True
        top_row = (i + half - corner[0]) // stride
        top_col = (j + half - corner[1]) // stride
        for a in range(lines):
            row = min(max(top_row - a, 0), shape[0] - 1)
            for b in range(lines):
                dirty[row * shape[1] + min(max(top_col - b, 0), shape[1] - 1)] = True
    if not changed:
        return hits
    out = hits.copy()
    tested = out.reshape(-1)
    for cell in np.flatnonzero(dirty):
        a, b = cell // shape[1], cell % shape[1]
        base = (corner[0] + stride * a + half) * width + corner[1] + stride * b + half
        tested[cell] = False
        for step in steps:
            if flat[base + step]:
                tested[cell] = True
                break
    return out


@numba.njit(cache=True, nogil=True)
def lattice_graph(free, blocked_u, blocked_v):
    """CSR arrays of the 4-connected moves between free cells, each undirected edge once.

    Each row's columns ascend (``n + 1``, the move along v, before ``n + columns``), as
    in ``scipy.sparse.coo_matrix(...).tocsr()``: Dijkstra then breaks ties the same way.

    Args:
        free: bool lattice ``(rows, columns)``.
        blocked_u: bool ``(rows - 1, columns)``: edge ``(a, b)-(a + 1, b)`` failed.
        blocked_v: bool ``(rows, columns - 1)``: edge ``(a, b)-(a, b + 1)`` failed.

    Returns:
        ``(indptr, indices)`` of the ``(N, N)`` adjacency (all weights 1).
    """
    rows, columns = free.shape
    indptr = np.zeros(rows * columns + 1, np.int32)
    indices = np.empty(2 * rows * columns, np.int32)
    e = 0
    for a in range(rows):
        for b in range(columns):
            node = a * columns + b
            if free[a, b]:
                if b + 1 < columns and free[a, b + 1] and not blocked_v[a, b]:
                    indices[e] = node + 1
                    e += 1
                if a + 1 < rows and free[a + 1, b] and not blocked_u[a, b]:
                    indices[e] = node + columns
                    e += 1
            indptr[node + 1] = e
    return indptr, indices[:e]
