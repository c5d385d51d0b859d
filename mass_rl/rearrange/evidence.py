"""What one map says about another map's instance: did it see the instance's place without it?

A voxel map stores surfaces, not free space: a voxel one map lacks may have
been free or merely unseen. A voxel ``(i, j, k)`` of an instance is
*contradicted* by the other map when

- no voxel of the class in the other map (any of its instances of the
  class) lies within ``tolerance`` voxels (Chebyshev distance; the default,
  1, forgives one voxel of quantisation jitter);
- in each of the 3 x 3 columns around ``(i, j)`` the other map observed a
  surface at or below layer ``k``: a voxel of another class (the table top
  under a mug, or in its very voxel when the object is as flat as a credit
  card; the floor beneath a door that swung out), or the top of a thin
  layer of the class (at most two voxels deep: a closed lid seen from above);
- and none of those columns holds a face of the class in the other map
  (more than two voxels stacked up the column): there the other map saw the
  object's side, maybe only lower down (a door seen from a crouch only up
  to mid-height), not its absence.

Seeing the surfaces around and under a place, from an agent's camera
heights, means looking through that place (or seeing it filled by
something else): in that map the object was not there. Unseen parts of an
unchanged object (its far side, a cabinet's flank or top) fail the test:
some of their columns lie under the object's own body, where the other map
saw nothing but the object itself, or nothing at all.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy import ndimage

from mass_rl.rearrange.instances import Instance, MapInstances, voxel_keys

__all__ = ["contradicted_voxels"]

# The deepest column of a class's voxels that reads as a horizontal surface seen from
# above (a lid, a book's cover); deeper columns are vertical faces.
SURFACE_LAYERS = 2


def contradicted_voxels(
    instance: Instance, other_map: MapInstances, *, tolerance: int = 1
) -> np.ndarray:
    """The voxels of ``instance`` that ``other_map`` contradicts (see the module docstring).

    Args:
        instance: an instance of one map.
        other_map: the other map's instances and observed voxels.
        tolerance: keyword-only; voxels within this many voxels of the other
            map's voxels of the class are explained by them.

    Returns:
        int64 ``(K, 3)`` voxel indices, a subset of ``instance.voxels``.

    Raises:
        ValueError: for a negative ``tolerance``.

    Examples:
        A mug's place on a table, seen in the other map without the mug:

        >>> from envs import CLASS_INDEX
        >>> from mass_rl.mapping import VoxelGrid
        >>> from mass_rl.rearrange import instances_from_voxels
        >>> grid = VoxelGrid()
        >>> table = [[i, j, 15] for i in range(95, 106) for j in range(95, 106)]
        >>> mug = [[100, 100, 16], [100, 100, 17]]
        >>> (mug,) = instances_from_voxels(mug, CLASS_INDEX["mug"], grid=grid)
        >>> len(contradicted_voxels(mug, MapInstances.from_voxels(grid, [], table)))
        2
        >>> len(contradicted_voxels(mug, MapInstances.from_voxels(grid, [], table[:60])))  # half
        0
    """
    if isinstance(tolerance, bool) or not isinstance(tolerance, int) or tolerance < 0:
        raise ValueError(f"tolerance must be an int >= 0, got {tolerance!r}")
    pad = tolerance + 1  # room for the dilation and the 3 x 3 columns
    lo, hi = instance.voxels.min(0) - pad, instance.voxels.max(0) + pad + 1
    lo[2] = 0  # surfaces as far down as the grid goes
    same = _class_voxels(other_map, instance.class_index, lo, hi)
    local = tuple((instance.voxels - lo).T)
    explained = _dilated(same - lo, hi - lo, tolerance)[local]
    depth = np.zeros(tuple(hi[:2] - lo[:2]), dtype=np.int64)  # the class's voxels per column
    np.add.at(depth, (same[:, 0] - lo[0], same[:, 1] - lo[1]), 1)
    surfaces = _other_surfaces(other_map, same, lo, hi) | _thin_tops(same, depth, lo, hi)
    # A surface at or below each layer, in every column of the 3 x 3 neighbourhood ...
    below = np.logical_or.accumulate(surfaces, axis=2)
    seen = ndimage.minimum_filter(below, size=(3, 3, 1), mode="nearest")
    # ... and no face of the class among those columns.
    faces = ndimage.maximum_filter(depth > SURFACE_LAYERS, size=3, mode="nearest")
    return instance.voxels[~explained & seen[local] & ~faces[local[:2]]]


def _class_voxels(
    other_map: MapInstances, class_index: int, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """The other map's voxels of the class (all its instances) inside ``[lo, hi)``."""
    parts = [i.voxels for i in other_map.instances if i.class_index == class_index]
    voxels = np.vstack(parts) if parts else np.zeros((0, 3), np.int64)
    return voxels[((voxels >= lo) & (voxels < hi)).all(1)]


def _dilated(voxels: np.ndarray, shape: np.ndarray, tolerance: int) -> np.ndarray:
    """Dense mask of ``voxels`` grown by ``tolerance`` voxels (Chebyshev)."""
    mask = np.zeros(shape, dtype=bool)
    mask[tuple(voxels.T)] = True
    # A cube's maximum filter is the Chebyshev dilation, one axis at a time.
    return ndimage.maximum_filter(mask, size=2 * tolerance + 1, mode="constant")


def _other_surfaces(
    other_map: MapInstances, same: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """Dense mask of the crop ``[lo, hi)``: the other map's voxels not of the class."""
    grid = other_map.grid
    _, ny, nz = grid.shape
    keys = other_map.observed_keys
    # Keys ascend by i first: the crop's i-range is one contiguous run of keys.
    start, stop = np.searchsorted(keys, [max(lo[0], 0) * ny * nz, hi[0] * ny * nz])
    run = keys[start:stop]
    voxels = grid.unravel(torch.from_numpy(run[~np.isin(run, voxel_keys(same, grid))])).numpy()
    voxels = voxels[((voxels >= lo) & (voxels < hi)).all(1)]
    mask = np.zeros(tuple(hi - lo), dtype=bool)
    mask[tuple((voxels - lo).T)] = True
    return mask


def _thin_tops(same: np.ndarray, depth: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Dense mask of the crop: the top voxel of each column the class covers thinly."""
    top = np.full(depth.shape, -1, dtype=np.int64)
    np.maximum.at(top, (same[:, 0] - lo[0], same[:, 1] - lo[1]), same[:, 2] - lo[2])
    i, j = np.nonzero((depth > 0) & (depth <= SURFACE_LAYERS))
    mask = np.zeros(tuple(hi - lo), dtype=bool)
    mask[i, j, top[i, j]] = True
    return mask
