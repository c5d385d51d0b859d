"""Compiled CPU kernels (numba) of the per-frame map update.

A frame's update is a few dozen array passes over its ~50k pixels and
thousands of voxels. In numpy and torch each pass is a separate call with
its own temporary, and their fixed costs added up to more than half of a
simulator step (``benchmarks/agent_overhead.py``). No library groups pixels
by voxel, merges keys into a sorted index or applies Eq. 1 to scattered
float16 rows in one pass, so these loops are written by hand and compiled
with numba (``cache=True``: compiled once per machine, about 5 s; then a
process's first frame loads them, about 0.15 s).

Each kernel has a tensor twin (the path on other devices) that the tests
compare it with, to the bit where the twin's float32 steps are the same:
the kernels never fuse a multiply and an add, and round to float16 as
torch does.
"""

from __future__ import annotations

import threading

import numba
import numpy as np

__all__ = [
    "add_to_halves",
    "column_obstacles",
    "fuse_stats",
    "group_frame",
    "half_bits",
    "index_labels",
    "key_columns",
    "locate_and_merge",
    "pixel_keys",
    "scale_halves",
    "world_points",
]

_EMPTY_SLOT = -1
# Fibonacci hashing: keys of neighbouring voxels land far apart in the table.
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


# -- per pixel: voxel keys and class labels --------------------------------------------------------
@numba.njit(cache=True, nogil=True, inline="always")
def _usable(depth, max_range, finite_range):
    """0 means no hit; NaN fails both comparisons; inf fails ``<=`` a finite range.

    Bitwise ``&``, not ``and``: no branches, so the pixel loops vectorise.
    """
    return (depth > 0) & (depth <= max_range) & (finite_range | (np.abs(depth) < np.inf))


@numba.njit(cache=True, nogil=True, inline="always")
def _world(rays, i, depth, rotation_row, position):
    """One world coordinate of pixel ``i``: ``(R_row . ray) * depth + t``, each step in float32."""
    x = rotation_row[0] * rays[0, i]
    x = x + rotation_row[1] * rays[1, i]
    x = x + rotation_row[2] * rays[2, i]
    return x * depth + position


@numba.njit(cache=True, nogil=True)
def world_points(depth, rays, rotation, translation, max_range):
    """Every pixel as a world point, and whether its depth is usable (as the torch twin).

    Args:
        depth: float32 ``(H * W,)`` planar depth.
        rays: float32 ``(3, H * W)`` camera-frame rays at z = 1.
        rotation: float32 ``(3, 3)`` camera-to-world rotation.
        translation: float32 ``(3,)`` camera position.
        max_range: float32 farthest usable depth.

    Returns:
        ``(points, valid)``: float32 ``(3, H * W)`` (the camera position where the
        depth is not usable) and bool ``(H * W,)``.
    """
    points = np.empty((3, len(depth)), np.float32)
    valid = np.empty(len(depth), np.bool_)
    finite_range = np.isfinite(max_range)
    for i in range(len(depth)):
        valid[i] = _usable(depth[i], max_range, finite_range)
        d = depth[i] if valid[i] else np.float32(0.0)
        for axis in range(3):
            points[axis, i] = _world(rays, i, d, rotation[axis], translation[axis])
    return points, valid


@numba.njit(cache=True, nogil=True)
def pixel_keys(depth, rays, rotation, translation, max_range, transform, shape, sentinel, keys):
    """Each pixel's voxel key, ``sentinel`` for unusable depth or a point off the grid.

    The points are :func:`world_points`'; a point's cell is ``floor(p * scale + offset)``
    in float32, as ``VoxelGrid.cell_coordinates``.

    Args:
        depth, rays, rotation, translation, max_range: as :func:`world_points`.
        transform: float32 ``(scale, offset_x, offset_y, offset_z)``.
        shape: int64 ``(nx, ny, nz)`` of the grid.
        sentinel: the key of dropped pixels.
        keys: ``(H * W,)`` integer output.
    """
    finite_range = np.isfinite(max_range)
    scale, nx, ny, nz = transform[0], shape[0], shape[1], shape[2]
    rx, ry, rz = rotation[0], rotation[1], rotation[2]
    tx, ty, tz = translation[0], translation[1], translation[2]
    ox, oy, oz = transform[1], transform[2], transform[3]
    for i in range(len(depth)):
        d = depth[i]
        cx = np.floor(_world(rays, i, d, rx, tx) * scale + ox)
        cy = np.floor(_world(rays, i, d, ry, ty) * scale + oy)
        cz = np.floor(_world(rays, i, d, rz, tz) * scale + oz)
        inside = (cx >= 0) & (cx < nx) & (cy >= 0) & (cy < ny) & (cz >= 0) & (cz < nz)
        key = (np.int64(cx) * ny + np.int64(cy)) * nz + np.int64(cz) if inside else sentinel
        keys[i] = key if _usable(d, max_range, finite_range) else sentinel


@numba.njit(cache=True, nogil=True)
def index_labels(class_index, confidence, threshold, one_hot):
    """Per-pixel class and mass from class indices (-1: no detection) and confidences.

    Args:
        class_index: integer ``(N,)`` classes.
        confidence: float32 ``(N,)`` probabilities of those classes, or ``(0,)`` for 1.
        threshold: float32; a class enters where its confidence is ``>= threshold``.
        one_hot: mass 1 instead of the confidence where it passes.

    Returns:
        ``(cls, weight, low, high)``: int64 classes (-1 made 0), float32 mass (0 for
        -1 and below the threshold), and the smallest and largest class index given
        (0, 0 for no pixels).
    """
    n = len(class_index)
    cls = np.empty(n, np.int64)
    weight = np.empty(n, np.float32)
    low = high = class_index[0] if n else 0
    for i in range(n):
        c = class_index[i]
        low, high = min(low, c), max(high, c)
        cls[i] = max(c, 0)
        passed = c >= 0
        if len(confidence):
            passed &= confidence[i] >= threshold
            weight[i] = (np.float32(1.0) if one_hot else confidence[i]) if passed else 0.0
        else:
            weight[i] = 1.0 if passed else 0.0
    return cls, weight, np.int64(low), np.int64(high)


# -- a frame's pixels grouped by voxel and by (voxel, class) ---------------------------------------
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
def _slot_of(key, bits, scratch, num_voxels):
    """The voxel slot of ``key``, adding it (as ``num_voxels``) when new: linear probing."""
    table_keys, table_slots, slot_at, voxel_keys, counts, sums, pair_head = scratch[:7]
    mask = (1 << bits) - 1
    h = np.int64((np.uint64(key) * _GOLDEN) >> np.uint64(64 - bits))
    while True:
        stored = table_keys[h]
        if stored == key:
            return table_slots[h], num_voxels
        if stored == _EMPTY_SLOT:
            table_keys[h], table_slots[h], slot_at[num_voxels] = key, num_voxels, h
            voxel_keys[num_voxels], counts[num_voxels] = key, 0
            sums[num_voxels] = 0.0
            pair_head[num_voxels] = _EMPTY_SLOT
            return num_voxels, num_voxels + 1
        h = (h + 1) & mask


@numba.njit(cache=True, nogil=True)
def _pair_of(slot, cls, scratch, num_pairs):
    """The pair ``(slot, cls)``, adding it (as ``num_pairs``) when new: one list per voxel."""
    pair_head, pair_next, pair_cls, mass = scratch[6:]
    p = pair_head[slot]
    while p != _EMPTY_SLOT:
        if pair_cls[p] == cls:
            return p, num_pairs
        p = pair_next[p]
    pair_cls[num_pairs], mass[num_pairs] = cls, 0.0
    pair_next[num_pairs] = pair_head[slot]
    pair_head[slot] = num_pairs
    return num_pairs, num_pairs + 1


class _Scratch(threading.local):
    """Working arrays of :func:`group_frame`, kept from frame to frame (one set per thread).

    Fresh arrays for every frame nearly double the grouping's time (1.27
    against 0.70 ms on a 224 x 224 episode's frames: the allocator hands
    them out as untouched pages); these are allocated once for the largest
    frame so far and only the entries a frame uses are set. The hash table
    is left empty after every frame.
    """

    pixels = -1

    def arrays(self, pixels: int) -> tuple[np.ndarray, ...]:
        if pixels > self.pixels:
            self.pixels, n = pixels, pixels + 1
            table = 1 << (2 * n).bit_length()  # room for twice as many keys as pixels
            self.table = (np.full(table, _EMPTY_SLOT, np.int64), np.empty(table, np.int64))
            self.voxels = (
                np.empty(n, np.int64),  # the table position of each slot (to clear it)
                np.empty(n, np.int64),  # the key of each slot
                np.empty(n, np.int64),  # pixels per slot
                np.empty((n, 3), np.float64),  # colour sums per slot
                np.empty(n, np.int64),  # first pair of each slot
            )
            self.pairs = (np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.float64))
        return (*self.table, *self.voxels, *self.pairs)


_SCRATCH = _Scratch()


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
        the voxels in ascending key order (of ``keys``' dtype), and their
        (voxel, class) pairs ordered by voxel, then class, as in
        :class:`~mass_rl.mapping.FrameVoxels`.
    """
    scratch = _SCRATCH.arrays(len(keys))
    num_voxels, num_pairs = _group(keys, sentinel, cls, weights, colors, scratch)
    order = _ascending_order(scratch[3][:num_voxels])
    return _in_key_order(keys, order, len(colors) > 0, num_pairs, scratch)


def _ascending_order(keys: np.ndarray) -> np.ndarray:
    """The argsort of unique keys, by numpy's sort (an order of magnitude faster than numba's).

    Sorting ``key << bits | position`` beats ``np.argsort`` about 2x where it fits in int64.
    """
    bits = max(1, (len(keys) - 1).bit_length())
    if not len(keys) or int(keys.max()) >= 2 ** (62 - bits):
        return np.argsort(keys)
    packed = (keys << bits) | np.arange(len(keys))
    packed.sort()
    return packed & ((1 << bits) - 1)


@numba.njit(cache=True, nogil=True)
def _group(keys, sentinel, cls, weights, colors, scratch):
    """Voxels (in order of appearance) and (voxel, class) pairs of a frame's pixels.

    Returns the numbers of voxels and pairs; they are in ``scratch``, whose table is
    left empty again.
    """
    with_pairs, weighted, coloured = len(cls) > 0, len(weights) > 0, len(colors) > 0
    table_keys, _, slot_at, _, counts, sums, _, _, _, mass = scratch
    bits = _table_bits(keys, sentinel)
    num_voxels = num_pairs = 0
    last_key, slot, last_cls, pair = sentinel, -1, -1, -1
    for i in range(len(keys)):
        key = keys[i]
        if key == sentinel:
            continue
        if key != last_key:  # neighbouring pixels mostly share a voxel: one lookup a run
            slot, num_voxels = _slot_of(key, bits, scratch, num_voxels)
            last_key, last_cls = key, -1
        counts[slot] += 1
        if coloured:
            for channel in range(3):
                sums[slot, channel] += colors[i, channel]
        if with_pairs:
            if cls[i] != last_cls:
                pair, num_pairs = _pair_of(slot, cls[i], scratch, num_pairs)
                last_cls = cls[i]
            mass[pair] += weights[i] if weighted else 1.0
    for s in range(num_voxels):
        table_keys[slot_at[s]] = _EMPTY_SLOT
    return num_voxels, num_pairs


@numba.njit(cache=True, nogil=True)
def _in_key_order(keys, order, coloured, num_pairs, scratch):
    """The grouped frame with voxels in ``order`` (by key) and each voxel's pairs by class."""
    _, _, _, voxel_keys, counts, sums, pair_head, pair_next, pair_cls, mass = scratch
    num_voxels = len(order)
    out_keys = np.empty(num_voxels, keys.dtype)
    pixel_counts = np.empty(num_voxels, np.float32)
    color_sums = np.empty((num_voxels if coloured else 0, 3), np.float32)
    pair_voxel = np.empty(num_pairs, np.int64)
    out_cls = np.empty(num_pairs, np.int64)
    geo = np.empty(num_pairs, np.float32)
    p = 0
    for v in range(num_voxels):
        slot = order[v]
        out_keys[v] = voxel_keys[slot]
        count = np.float32(counts[slot])
        pixel_counts[v] = count
        if coloured:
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
    return out_keys, pixel_counts, color_sums, pair_voxel, out_cls, geo


# -- the sorted key index of the map's rows --------------------------------------------------------
@numba.njit(cache=True, nogil=True)
def _search_ascending(stored, size, queries):
    """``np.searchsorted(stored[:size], queries)`` for ascending queries, by galloping.

    Each search starts from the previous answer and doubles its step until it
    passes the query, then bisects: a frame's keys lie close together in the
    map, so this takes a few steps where a fresh binary search takes ~17.
    """
    found = np.empty(len(queries), np.int64)
    low = 0
    for q in range(len(queries)):
        value, step, high = queries[q], 1, low
        while high < size and stored[high] < value:
            low, high, step = high + 1, high + step, 2 * step
        high = min(high, size)
        while low < high:
            middle = (low + high) // 2
            if stored[middle] < value:
                low = middle + 1
            else:
                high = middle
        found[q] = low
    return found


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
    at = _search_ascending(stored, size, keys)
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


# -- Eq. 1 on the observed rows; float16 class values as bit patterns ------------------------------
@numba.njit(cache=True, nogil=True)
def fuse_stats(
    stats,
    rows,
    pixel_counts,
    color_sums,
    color_scale,
    pair_voxel,
    pair_cls,
    pair_geo,
    coefficients,
    scales,
    num_classes,
):
    """Eq. 1 on the observed rows' stats, in place, and the class-value increments of the pairs.

    Args:
        stats: float32 ``(capacity, 6)`` stats buffer: RGB, occupancy, count, age.
        rows: int64 row of each observed voxel.
        pixel_counts: float32 pixels per voxel.
        color_sums: float32 ``(T, 3)`` colour sums, or ``(0, 3)`` for none.
        color_scale: float32 factor from colour sums to [0, 1].
        pair_voxel: int64 voxel (index into ``rows``) of each pair.
        pair_cls: int64 class of each pair.
        pair_geo: float32 ``v_geo`` of each pair.
        coefficients: float32 ``(eps, 1 - eps)``.
        scales: float32 ``eps ** age`` by age; the last age is the one that rescales.
        num_classes: C.

    Returns:
        ``(at, added, due, due_scale)``: flat positions ``row * C + class`` in the
        class values and what to add there (already divided by the row's scale),
        and the rows whose scale is due to be folded into their values, with that scale
        (their age is reset to 0 here).
    """
    eps, rest = coefficients[0], coefficients[1]
    max_age = len(scales) - 1
    scale = np.empty(len(rows), np.float32)
    for v in range(len(rows)):
        row = rows[v]
        stats[row, 3] = stats[row, 3] * eps + rest
        stats[row, 4] = stats[row, 4] + np.float32(1.0)
        stats[row, 5] = stats[row, 5] + np.float32(1.0)
        if len(color_sums):
            pixels = pixel_counts[v] / color_scale
            for channel in range(3):
                mean = color_sums[v, channel] / pixels
                stats[row, channel] += (mean - stats[row, channel]) / stats[row, 4]
        scale[v] = scales[int(stats[row, 5])]
    at = np.empty(len(pair_voxel), np.int64)
    added = np.empty(len(pair_voxel), np.float32)
    for p in range(len(pair_voxel)):
        v = pair_voxel[p]
        at[p] = rows[v] * num_classes + pair_cls[p]
        added[p] = pair_geo[p] * rest / scale[v]
    num_due = 0
    for v in range(len(rows)):
        if stats[rows[v], 5] >= max_age:
            num_due += 1
    due = np.empty(num_due, np.int64)
    due_scale = np.empty(num_due, np.float32)
    d = 0
    for v in range(len(rows)):
        if stats[rows[v], 5] >= max_age:
            due[d], due_scale[d] = rows[v], scale[v]
            stats[rows[v], 5] = 0.0
            d += 1
    return at, added, due, due_scale


# float16 bit pattern -> float32 value, exact (numba has no float16 on the CPU).
HALF_TO_FLOAT = np.arange(2**16, dtype=np.uint16).view(np.float16).astype(np.float32)


@numba.njit(cache=True, nogil=True)
def half_bits(f):
    """The float16 bit pattern nearest the float32 of bit pattern ``f`` (ties to even).

    The same result as numpy's and torch's casts: numpy's ``npy_floatbits_to_halfbits``
    (numpy/_core/src/npymath/halffloat.cpp) without its floating-point status flags.
    """
    sign = np.uint16((f & 0x80000000) >> 16)
    exponent = f & 0x7F800000
    if exponent >= 0x47800000:  # inf, NaN or overflow
        significand = f & 0x007FFFFF
        if exponent == 0x7F800000 and significand != 0:  # NaN: keep it one
            return np.uint16(sign + max(0x7C00 + (significand >> 13), 0x7C01))
        return np.uint16(sign + 0x7C00)
    if exponent <= 0x38000000:  # subnormal or zero
        if exponent < 0x33000000:
            return sign
        shifted = (0x00800000 + (f & 0x007FFFFF)) >> (113 - (exponent >> 23))
        # The shift may drop up to 11 bits: the tie test looks at them in f.
        if (shifted & 0x00003FFF) != 0x00001000 or (f & 0x000007FF):
            shifted += 0x00001000
        return np.uint16(sign + (shifted >> 13))
    significand = f & 0x007FFFFF
    if (significand & 0x00003FFF) != 0x00001000:  # not a tie to an even half: round up
        significand += 0x00001000
    # A carry out of the significand bumps the exponent (to inf at worst): as it should.
    return np.uint16(sign + ((exponent - 0x38000000) >> 13) + (significand >> 13))


@numba.njit(cache=True, nogil=True)
def _store_halves(values, at, floats):
    """``values[at[i]] = float16(floats[i])`` on float16 bit patterns (``floats`` is reused)."""
    bits = floats.view(np.uint32)
    for i in range(len(at)):
        values[at[i]] = half_bits(bits[i])


@numba.njit(cache=True, nogil=True)
def add_to_halves(values, at, added):
    """``values[at] += added`` on flat float16 bit patterns, in float32 as torch's twin."""
    sums = np.empty(len(at), np.float32)
    for i in range(len(at)):
        sums[i] = HALF_TO_FLOAT[values[at[i]]] + added[i]
    _store_halves(values, at, sums)


@numba.njit(cache=True, nogil=True)
def scale_halves(values, rows, scale):
    """``values[rows] *= scale[:, None]`` on ``(N, C)`` float16 bit patterns, in float32."""
    products = np.empty(values.shape[1], np.float32)
    bits = products.view(np.uint32)
    for r in range(len(rows)):
        row = values[rows[r]]
        for c in range(len(row)):
            products[c] = HALF_TO_FLOAT[row[c]] * scale[r]
        for c in range(len(row)):
            if row[c] & 0x7FFF:  # most classes are 0 (or -0), which stay as they are
                row[c] = half_bits(bits[c])


# -- per-column queries ----------------------------------------------------------------------------
@numba.njit(cache=True, nogil=True)
def key_columns(keys, nz):
    """The columns ``key // nz`` of ascending keys, each once (ascending)."""
    columns = np.empty(len(keys), np.int64)
    n = 0
    for key in keys:
        column = np.int64(key) // nz
        if n == 0 or columns[n - 1] != column:
            columns[n] = column
            n += 1
    return columns[:n]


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
    ascending = True
    for k in range(1, len(bounds)):
        ascending &= bounds[k - 1] <= bounds[k]
    if ascending:  # e.g. touched columns
        found = _search_ascending(stored, len(stored), bounds)
    else:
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
