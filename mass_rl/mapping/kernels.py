"""Compiled CPU kernels (numba) of the per-frame map update.

A frame's update is a few dozen array passes over its ~50k pixels and few
thousand voxels. In numpy and torch each pass is a separate call with its
own temporary, and the calls' fixed costs add up to milliseconds per frame:
more than a quarter of a simulator step. No library groups pixels by voxel,
or merges keys into a sorted index, in one pass, so these loops are written
by hand and compiled with numba (``cache=True``: compiled once per machine).
Each kernel has a torch twin (the reference, and the path on other devices)
that the tests compare it with.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["group_frame", "locate_and_merge"]

_EMPTY_SLOT = -1
# Fibonacci hashing: keys of neighbouring voxels land far apart in the table.
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


@numba.njit(cache=True, nogil=True)
def _table_bits(keys: np.ndarray, sentinel: int) -> int:
    """Bits of a hash table with room for twice the frame's runs of equal keys."""
    runs = 1
    for i in range(1, len(keys)):
        if keys[i] != keys[i - 1] and keys[i] != sentinel:
            runs += 1
    bits = 4
    while (1 << bits) < 2 * runs:
        bits += 1
    return bits


@numba.njit(cache=True, nogil=True)
def _slot_of(key, table_keys, table_slots, bits, voxel_keys, num_voxels):
    """The voxel slot of ``key``, adding it (as ``num_voxels``) when new: linear probing."""
    mask = (1 << bits) - 1
    h = np.int64((np.uint64(key) * _GOLDEN) >> np.uint64(64 - bits))
    while True:
        stored = table_keys[h]
        if stored == key:
            return table_slots[h], num_voxels
        if stored == _EMPTY_SLOT:
            table_keys[h] = key
            table_slots[h] = num_voxels
            voxel_keys[num_voxels] = key
            return num_voxels, num_voxels + 1
        h = (h + 1) & mask


@numba.njit(cache=True, nogil=True)
def _pair_of(slot, cls, pair_head, pair_next, pair_cls, num_pairs):
    """The pair ``(slot, cls)``, adding it (as ``num_pairs``) when new: one list per voxel."""
    p = pair_head[slot]
    while p != _EMPTY_SLOT:
        if pair_cls[p] == cls:
            return p, num_pairs
        p = pair_next[p]
    pair_cls[num_pairs] = cls
    pair_next[num_pairs] = pair_head[slot]
    pair_head[slot] = num_pairs
    return num_pairs, num_pairs + 1


def group_frame(
    keys: np.ndarray,
    sentinel: int,
    cls: np.ndarray,
    weights: np.ndarray,
    colors: np.ndarray,
) -> tuple[np.ndarray, ...]:
    """Group a frame's pixels by voxel and by (voxel, class), in one pass over them.

    Args:
        keys: ``(N,)`` integer voxel key per pixel; ``sentinel`` marks dropped pixels.
        sentinel: the key of dropped pixels.
        cls: int64 ``(N,)`` class per pixel, or ``(0,)`` for no pairs.
        weights: float32 ``(N,)`` class mass per pixel, or ``(0,)`` for mass 1.
        colors: ``(N, 3)`` pixel colours, or ``(0, 3)`` for none.

    Returns:
        ``(voxel_keys, pixel_counts, color_sums, pair_voxel, pair_cls, pair_geo)``:
        the voxels in ascending key order, and their (voxel, class) pairs
        ordered by voxel, then class, as in :class:`~mass_rl.mapping.FrameVoxels`.
    """
    voxel_keys, *grouped = _group(keys, sentinel, cls, weights, colors)
    return _in_key_order(voxel_keys, _ascending_order(voxel_keys), *grouped)


def _ascending_order(keys: np.ndarray) -> np.ndarray:
    """The argsort of unique keys, by numpy's sort (an order of magnitude faster than numba's).

    Sorting ``key << bits | position`` beats ``np.argsort`` about 2x where it fits in int64.
    """
    bits = max(1, (len(keys) - 1).bit_length())
    if not len(keys) or int(keys.max()) >= 2 ** (62 - bits):
        return np.argsort(keys)
    packed = (keys.astype(np.int64) << bits) | np.arange(len(keys))
    packed.sort()
    return packed & ((1 << bits) - 1)


@numba.njit(cache=True, nogil=True)
def _group(keys, sentinel, cls, weights, colors):
    """Voxels (in order of appearance) and (voxel, class) pairs of a frame's pixels."""
    n = len(keys)
    with_pairs, weighted, coloured = len(cls) > 0, len(weights) > 0, len(colors) > 0
    bits = _table_bits(keys, sentinel)
    table_keys = np.full(1 << bits, _EMPTY_SLOT, np.int64)
    table_slots = np.empty(1 << bits, np.int64)
    capacity = 1 << (bits - 1)  # twice the runs bound the voxels
    voxel_keys = np.empty(capacity, keys.dtype)
    counts = np.zeros(capacity, np.int64)
    sums = np.zeros((capacity if coloured else 0, 3), np.float64)
    pair_head = np.full(capacity, _EMPTY_SLOT, np.int64)
    pair_size = n if with_pairs else 0
    pair_next = np.empty(pair_size, np.int64)
    pair_cls = np.empty(pair_size, np.int64)
    mass = np.zeros(pair_size, np.float64)
    num_voxels = num_pairs = 0
    last_key, slot, last_cls, pair = sentinel, -1, -1, -1
    for i in range(n):
        key = keys[i]
        if key == sentinel:
            continue
        if key != last_key:  # neighbouring pixels mostly share a voxel: one lookup a run
            slot, num_voxels = _slot_of(key, table_keys, table_slots, bits, voxel_keys, num_voxels)
            last_key, last_cls = key, -1
        counts[slot] += 1
        if coloured:
            for channel in range(3):
                sums[slot, channel] += colors[i, channel]
        if with_pairs:
            if cls[i] != last_cls:
                pair, num_pairs = _pair_of(slot, cls[i], pair_head, pair_next, pair_cls, num_pairs)
                last_cls = cls[i]
            mass[pair] += weights[i] if weighted else 1.0
    return voxel_keys[:num_voxels], counts, sums, pair_head, pair_next, pair_cls, mass, num_pairs


@numba.njit(cache=True, nogil=True)
def _in_key_order(voxel_keys, order, counts, sums, pair_head, pair_next, pair_cls, mass, num_pairs):
    """The grouped frame with voxels in ``order`` (by key) and each voxel's pairs by class."""
    num_voxels = len(order)
    pixel_counts = np.empty(num_voxels, np.float32)
    color_sums = np.empty((num_voxels if len(sums) else 0, 3), np.float32)
    pair_voxel = np.empty(num_pairs, np.int64)
    out_cls = np.empty(num_pairs, np.int64)
    geo = np.empty(num_pairs, np.float32)
    p = 0
    for v in range(num_voxels):
        slot = order[v]
        count = np.float32(counts[slot])
        pixel_counts[v] = count
        if len(sums):
            for channel in range(3):
                color_sums[v, channel] = sums[slot, channel]
        first = p
        pair = pair_head[slot]
        while pair != _EMPTY_SLOT:  # insertion sort by class: a voxel has a few pairs
            at = p
            while at > first and out_cls[at - 1] > pair_cls[pair]:
                out_cls[at] = out_cls[at - 1]
                geo[at] = geo[at - 1]
                at -= 1
            out_cls[at] = pair_cls[pair]
            geo[at] = np.float32(mass[pair]) / count
            pair_voxel[p] = v
            p += 1
            pair = pair_next[pair]
    return voxel_keys[order], pixel_counts, color_sums, pair_voxel, out_cls, geo


@numba.njit(cache=True, nogil=True)
def locate_and_merge(stored, order, keys, size):
    """Rows of sorted unique ``keys`` in a sorted index, merging the new keys into it.

    Args:
        stored: the index's ``size`` sorted keys.
        order: int64 row of each stored key.
        keys: the keys to look up, ascending and unique.
        size: rows in use; new keys get rows ``size, size + 1, ...`` in key order.

    Returns:
        ``(rows, new_stored, new_order, fresh)``: the row of each key, the index
        with the new keys merged in (the inputs themselves when none is new),
        and the number of new keys; ``fresh`` is -1 (and the rest unset) when
        ``keys`` are not ascending and unique.
    """
    n = len(keys)
    rows = np.empty(n, np.int64)
    for i in range(1, n):
        if keys[i] <= keys[i - 1]:
            return rows, stored, order, -1
    at = np.searchsorted(stored, keys)
    fresh = 0
    for i in range(n):
        if at[i] < size and stored[at[i]] == keys[i]:
            rows[i] = order[at[i]]
        else:
            rows[i] = size + fresh
            fresh += 1
    if not fresh:
        return rows, stored, order, 0
    new_stored = np.empty(size + fresh, stored.dtype)
    new_order = np.empty(size + fresh, np.int64)
    src = dst = 0
    for i in range(n):
        if rows[i] < size:
            continue
        count = at[i] - src  # the stored keys below this new one, then the new one
        new_stored[dst : dst + count] = stored[src : at[i]]
        new_order[dst : dst + count] = order[src : at[i]]
        src, dst = at[i], dst + count
        new_stored[dst] = keys[i]
        new_order[dst] = rows[i]
        dst += 1
    new_stored[dst:] = stored[src:size]
    new_order[dst:] = order[src:size]
    return rows, new_stored, new_order, fresh


# float16 bit pattern -> float32 value, exact (numba has no float16 on the CPU).
HALF_TO_FLOAT = np.arange(2**16, dtype=np.uint16).view(np.float16).astype(np.float32)


@numba.njit(cache=True, nogil=True)
def column_obstacles(stored, order, columns, nz, first, last, stats, values, classes, limits):
    """Per column: whether a voxel of layers ``[first, last)`` in it is an obstacle.

    A voxel is one when its occupancy exceeds ``limits[0]`` and no class of
    ``classes`` has a probability above ``limits[1]`` (values are read as
    ``values[row, c] * eps ** age``, as :meth:`SemanticVoxelMap.obstacles` does).

    Args:
        stored: the map's sorted voxel keys; a column's voxels have keys
            ``[col * nz, (col + 1) * nz)``.
        order: int64 row of each stored key.
        columns: int64 flat column indices.
        nz: voxel layers per column.
        first: the band's first layer.
        last: the layer after its last one.
        stats: float32 ``(rows, 6)`` stats buffer (occupancy at 3, age at 5).
        values: ``(rows, C)`` class values as their float16 bit patterns (uint16).
        classes: int64 classes that are no obstacle (may be empty).
        limits: float32 ``(min_occupancy, ignore_above, eps ** 0, eps ** 1, ...)``.

    Returns:
        bool ``(len(columns),)``.
    """
    out = np.zeros(len(columns), np.bool_)
    bounds = np.empty(2 * len(columns), stored.dtype)
    for c in range(len(columns)):
        bounds[2 * c] = columns[c] * nz + first
        bounds[2 * c + 1] = columns[c] * nz + last
    found = np.searchsorted(stored, bounds)
    for c in range(len(columns)):
        for p in range(found[2 * c], found[2 * c + 1]):
            row = order[p]
            if not stats[row, 3] > limits[0]:
                continue
            top = np.float32(-np.inf)
            for k in classes:
                top = max(top, HALF_TO_FLOAT[values[row, k]])
            if len(classes) and top * limits[2 + int(stats[row, 5])] > limits[1]:
                continue
            out[c] = True
            break
    return out
