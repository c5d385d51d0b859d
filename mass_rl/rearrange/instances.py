"""Object instances in a semantic voxel map: per class, 3D connected components.

A voxel belongs to class ``c`` when its probability of ``c`` exceeds a
threshold (strictly, as in :meth:`SemanticVoxelMap.class_voxels`); the voxels
of one class that touch form one instance. The components are 3D, so two
objects of one class stacked with at least one voxel layer (5 cm) of another
class or of free space between them are two instances (the official MaSS code
takes 2D top-down contours and merges them).

Connectivity is 26 by default (voxels sharing a face, an edge or a corner):
at 5 cm a thin or slanted surface (a pen, a plate's rim, a door panel at an
angle) is rasterised into voxels that often touch only along edges or
corners, and 6-connectivity would shatter it into fragments below the
minimum size. The price is that two objects of one class merge unless a
whole empty (or other-class) voxel separates them; 6 and 18 are options.
Surfaces seen from far at a low image resolution are sampled more sparsely
than the voxels and fall apart into fragments all the same: prefer the
benchmark's 224 x 224 images for detection.

Labelling works on all classes at once and never loops over voxels: every
(voxel, class) pair above the threshold gets the key ``class * cells +
voxel key``, neighbours are found by binary search on the sorted keys (half
the neighbourhood, 13 offsets at 26-connectivity, so each edge once) and
:func:`scipy.sparse.csgraph.connected_components` labels the graph. Keys of
different classes never meet, so components never mix classes.

Coordinates are those of the map: the world frame relative to the episode
start (z up, metres).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from envs.classes import CLASS_INDEX, CLASSES, OPENABLE_TYPES, PICKUPABLE_TYPES
from mass_rl.mapping import SemanticVoxelMap, VoxelGrid

__all__ = [
    "DEFAULT_CLASSES",
    "Instance",
    "InstanceExtractor",
    "MapInstances",
    "instances_from_voxels",
    "voxel_keys",
]

#: The classes a rearrangement can change: pickupables (moved) and openables (opened).
DEFAULT_CLASSES: tuple[str, ...] = (*PICKUPABLE_TYPES, *OPENABLE_TYPES)
CONNECTIVITIES = (6, 18, 26)


@dataclass(frozen=True, eq=False)
class Instance:
    """One connected component of one class's voxels.

    Args:
        class_index: the class (an index into ``envs.CLASSES``).
        voxels: int64 ``(M, 3)`` voxel indices ``(i, j, k)``, in key order.
        centroid: ``(3,)`` mean of the voxel centres, world metres.
        color: ``(3,)`` mean voxel RGB in [0, 1].
        lower: ``(3,)`` lower corner of the voxels' bounding box, world metres.
        upper: ``(3,)`` upper corner of the voxels' bounding box, world metres.
        confidence: mean class probability of the voxels.
    """

    class_index: int
    voxels: np.ndarray
    centroid: np.ndarray
    color: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    confidence: float

    @property
    def class_name(self) -> str:
        """The class name, e.g. ``"mug"``."""
        return CLASSES[self.class_index]

    @property
    def num_voxels(self) -> int:
        """How many voxels the instance has."""
        return len(self.voxels)

    def to_dict(self) -> dict:
        """A JSON-able summary (no voxel list).

        Returns:
            ``class``, ``num_voxels``, ``centroid``, ``color``, ``lower``,
            ``upper`` and ``confidence`` as plain Python values.
        """
        return {
            "class": self.class_name,
            "num_voxels": self.num_voxels,
            "centroid": self.centroid.tolist(),
            "color": self.color.tolist(),
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
            "confidence": self.confidence,
        }


@dataclass(frozen=True, eq=False)
class MapInstances:
    """A map's instances and the keys of every voxel it observed (any class).

    The observed keys are what :func:`~mass_rl.rearrange.evidence.contradicted_voxels`
    consults to decide whether a map saw the place of the other map's voxels.

    Args:
        grid: the voxel grid of the map.
        instances: the instances.
        observed_keys: int64 ``(N,)`` sorted linear keys of all observed voxels.
    """

    grid: VoxelGrid
    instances: tuple[Instance, ...]
    observed_keys: np.ndarray

    @classmethod
    def from_voxels(
        cls, grid: VoxelGrid, instances: Sequence[Instance], observed: np.ndarray
    ) -> MapInstances:
        """Build from the observed voxels' indices (e.g. for maps made by hand).

        Args:
            grid: the voxel grid.
            instances: the instances.
            observed: ``(N, 3)`` integer indices of the observed voxels, in any
                order, repeats allowed.

        Returns:
            The :class:`MapInstances`.

        Examples:
            >>> MapInstances.from_voxels(VoxelGrid(), [], [[0, 0, 1], [0, 0, 0]]).observed_keys
            array([0, 1])
        """
        observed = np.asarray(observed, dtype=np.int64).reshape(-1, 3)
        return cls(grid, tuple(instances), np.unique(voxel_keys(observed, grid)))


def voxel_keys(voxels: np.ndarray, grid: VoxelGrid) -> np.ndarray:
    """Linear keys of in-grid voxel indices (numpy face of :meth:`VoxelGrid.ravel`).

    Args:
        voxels: int64 ``(M, 3)`` voxel indices.
        grid: the grid.

    Returns:
        int64 ``(M,)`` keys.

    Examples:
        >>> voxel_keys(np.array([[1, 2, 3]]), VoxelGrid())
        array([20611])
    """
    return grid.ravel(torch.from_numpy(np.ascontiguousarray(voxels, dtype=np.int64))).numpy()


def _offsets(connectivity: int) -> np.ndarray:
    """Half of the neighbour offsets (one of each ``+d, -d`` pair): each edge once."""
    steps = [d for d in itertools.product((-1, 0, 1), repeat=3) if d > (0, 0, 0)]
    order = {6: 1, 18: 2, 26: 3}[connectivity]  # max nonzero coordinates of a neighbour
    return np.array([d for d in steps if np.count_nonzero(d) <= order], dtype=np.int64)


def _check_components(min_voxels: int, connectivity: int) -> None:
    if isinstance(min_voxels, bool) or not isinstance(min_voxels, int) or min_voxels < 1:
        raise ValueError(f"min_voxels must be an int >= 1, got {min_voxels!r}")
    if connectivity not in CONNECTIVITIES:
        raise ValueError(f"connectivity must be one of {CONNECTIVITIES}, got {connectivity!r}")


def _component_labels(
    voxels: np.ndarray, classes: np.ndarray, keys: np.ndarray, grid: VoxelGrid, connectivity: int
) -> np.ndarray:
    """Component label per (voxel, class) pair, given their sorted ``class * cells + key``."""
    shape = np.array(grid.shape)
    rows, cols = [], []
    for offset in _offsets(connectivity):
        neighbour = voxels + offset
        source = np.flatnonzero(((neighbour >= 0) & (neighbour < shape)).all(1))
        wanted = classes[source] * grid.num_cells + voxel_keys(neighbour[source], grid)
        at = np.searchsorted(keys, wanted).clip(max=len(keys) - 1)
        hit = keys[at] == wanted
        rows.append(source[hit])
        cols.append(at[hit])
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    graph = coo_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(len(keys),) * 2)
    return connected_components(graph, directed=False)[1]


def instances_from_voxels(
    voxels: np.ndarray | torch.Tensor,
    class_index: int | np.ndarray | torch.Tensor,
    *,
    grid: VoxelGrid,
    colors: np.ndarray | torch.Tensor | None = None,
    probs: np.ndarray | torch.Tensor | None = None,
    min_voxels: int = 2,
    connectivity: int = 26,
) -> list[Instance]:
    """Group labelled voxels into instances: per class, 3D connected components.

    Args:
        voxels: ``(M, 3)`` integer voxel indices inside ``grid`` (world
            points convert with ``grid.world_to_index``); a voxel may repeat
            with different classes, not with the same one.
        class_index: the class of each voxel, ``(M,)``, or one class for all.
        grid: keyword-only; the grid the indices refer to.
        colors: keyword-only; ``(M, 3)`` RGB in [0, 1] (default black).
        probs: keyword-only; ``(M,)`` class probabilities (default 1).
        min_voxels: keyword-only; smaller components are dropped (default 2:
            a lone voxel is the typical trace of a spurious detection, while
            the smallest objects, a key chain or a credit card, fill two).
        connectivity: keyword-only; 6, 18 or 26 (default; see the module docstring).

    Returns:
        The instances, ordered by class, then by their first voxel's key.

    Raises:
        ValueError: for mismatched shapes, voxels outside the grid, a class
            outside ``envs.CLASSES``, a repeated (voxel, class) pair or a bad option.

    Examples:
        >>> from envs import CLASS_INDEX
        >>> grid = VoxelGrid()
        >>> column = np.array([[10, 10, k] for k in (3, 4, 6, 7)])  # a gap at k = 5
        >>> found = instances_from_voxels(column, CLASS_INDEX["plate"], grid=grid)
        >>> [(i.class_name, i.num_voxels) for i in found]
        [('plate', 2), ('plate', 2)]
    """
    _check_components(min_voxels, connectivity)
    voxels = np.asarray(voxels, dtype=np.int64).reshape(-1, 3)
    count = len(voxels)
    classes = np.broadcast_to(np.asarray(class_index, dtype=np.int64), (count,))
    colors = np.zeros((count, 3)) if colors is None else np.asarray(colors, np.float64)
    probs = np.ones(count) if probs is None else np.asarray(probs, np.float64)
    if colors.shape != (count, 3) or probs.shape != (count,):
        raise ValueError(
            f"colors must be ({count}, 3) and probs ({count},) for {count} voxels,"
            f" got {colors.shape} and {probs.shape}"
        )
    if count and not ((voxels >= 0) & (voxels < np.array(grid.shape))).all():
        raise ValueError(f"voxel indices must lie inside the grid's shape {grid.shape}")
    if count and not (0 <= classes.min() and classes.max() < len(CLASSES)):
        raise ValueError(
            f"class indices must be in [0, {len(CLASSES)}), got {classes.min()}..{classes.max()}"
        )
    return _build(voxels, classes, colors, probs, grid, min_voxels, connectivity)


def _build(
    voxels: np.ndarray,
    classes: np.ndarray,
    colors: np.ndarray,
    probs: np.ndarray,
    grid: VoxelGrid,
    min_voxels: int,
    connectivity: int,
) -> list[Instance]:
    """Instances of (voxel, class) pairs, in any order."""
    if not len(voxels):
        return []
    keys = classes * grid.num_cells + voxel_keys(voxels, grid)
    by_key = np.argsort(keys)
    keys = keys[by_key]
    if (np.diff(keys) == 0).any():
        raise ValueError("each (voxel, class) pair may occur only once")
    voxels, classes = voxels[by_key], classes[by_key]
    labels = _component_labels(voxels, classes, keys, grid, connectivity)
    return _summarise(labels, voxels, classes, colors[by_key], probs[by_key], grid, min_voxels)


def _summarise(
    labels: np.ndarray,
    voxels: np.ndarray,
    classes: np.ndarray,
    colors: np.ndarray,
    probs: np.ndarray,
    grid: VoxelGrid,
    min_voxels: int,
) -> list[Instance]:
    """One :class:`Instance` per labelled component of pairs sorted by (class, key)."""
    sizes = np.bincount(labels)
    # A stable sort by label keeps each component's pairs in (class, key) order.
    order = np.argsort(labels, kind="stable")
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    voxels = voxels[order]
    low = np.minimum.reduceat(voxels, starts)
    high = np.maximum.reduceat(voxels, starts) + 1
    means = np.add.reduceat(voxels.astype(np.float64), starts) / sizes[:, None]
    mean_colors = np.add.reduceat(colors[order], starts) / sizes[:, None]
    confidence = np.add.reduceat(probs[order], starts) / sizes
    # World coordinates in float64 (grid.index_to_world rounds to float32).
    origin, size = np.array(grid.lower), grid.voxel_size
    centroids = origin + (means + 0.5) * size
    first = order[starts]  # each component's first pair
    return [
        Instance(
            class_index=int(classes[first[c]]),
            voxels=voxels[starts[c] : starts[c] + sizes[c]],
            centroid=centroids[c],
            color=mean_colors[c],
            lower=origin + low[c] * size,
            upper=origin + high[c] * size,
            confidence=float(confidence[c]),
        )
        for c in np.argsort(first)
        if sizes[c] >= min_voxels
    ]


class InstanceExtractor:
    """Finds the instances of a :class:`SemanticVoxelMap` (see the module docstring).

    Args:
        classes: keyword-only; the class names to look for (default
            :data:`DEFAULT_CLASSES`: the pickupables and openables; structure
            and furniture never change in a rearrangement).
        threshold: keyword-only; a voxel counts for a class when its
            probability exceeds this (default 0.25: with the paper's
            epsilon of 0.5, more than half of one frame's pixels in the
            voxel showed the class, or the equivalent over several frames).
        min_voxels: keyword-only; smaller components are dropped (default 2).
        connectivity: keyword-only; 6, 18 or 26 (default).

    Raises:
        ValueError: for an unknown class name or an option out of range.

    Examples:
        >>> vmap = SemanticVoxelMap()
        >>> k = torch.tensor([[20.0, 0, 3.5], [0, 20, 3.5], [0, 0, 1]])
        >>> pose = torch.tensor([0.0, 0.0, 1.0, 0.0, 0.0])
        >>> mug = torch.full((8, 8), CLASS_INDEX["mug"])
        >>> _ = vmap.update(torch.full((8, 8), 1.0), k, pose, class_index=mug)
        >>> found = InstanceExtractor()(vmap)
        >>> [(i.class_name, i.num_voxels) for i in found.instances]
        [('mug', 64)]
    """

    def __init__(
        self,
        *,
        classes: Sequence[str] = DEFAULT_CLASSES,
        threshold: float = 0.25,
        min_voxels: int = 2,
        connectivity: int = 26,
    ):
        unknown = [name for name in classes if name not in CLASS_INDEX]
        if unknown or not len(classes):
            raise ValueError(
                f"classes must be a non-empty list of names from envs.CLASSES; unknown: {unknown}"
            )
        if not 0.0 <= float(threshold) < 1.0:
            raise ValueError(f"threshold must be a probability in [0, 1), got {threshold!r}")
        _check_components(min_voxels, connectivity)
        self.classes = tuple(classes)
        self.threshold = float(threshold)
        self.min_voxels = min_voxels
        self.connectivity = connectivity
        self._wanted = np.zeros(len(CLASSES), dtype=bool)  # by class index
        self._wanted[[CLASS_INDEX[name] for name in classes]] = True

    def __call__(self, vmap: SemanticVoxelMap) -> MapInstances:
        """The instances of ``vmap`` and its observed voxel keys.

        Args:
            vmap: the map (any device; the work happens on the CPU).

        Returns:
            The map's :class:`MapInstances`.

        Raises:
            ValueError: if the map has fewer classes than ``envs.CLASSES``.
        """
        if vmap.num_classes != len(CLASSES):
            raise ValueError(
                f"the map must have the {len(CLASSES)} classes of envs.CLASSES,"
                f" got {vmap.num_classes}"
            )
        keys = vmap.keys.cpu()
        probs = vmap.probs.cpu().numpy()
        # Threshold every class, then keep the wanted ones: cheaper than first copying
        # their columns; numpy's flat nonzero is ~10x faster than torch's 2D nonzero.
        hits = np.flatnonzero(probs > self.threshold)
        row, column = np.divmod(hits, probs.shape[1])
        wanted = self._wanted[column]
        hits, row, column = hits[wanted], row[wanted], column[wanted]
        instances = _build(
            vmap.grid.unravel(keys[row]).numpy(),
            column,
            vmap.colors.cpu().numpy()[row].astype(np.float64),
            probs.reshape(-1)[hits].astype(np.float64),
            vmap.grid,
            self.min_voxels,
            self.connectivity,
        )
        return MapInstances(vmap.grid, tuple(instances), keys.numpy())
