"""Top-down pictures of a semantic voxel map: a class per voxel column, seen floor, unseen.

The figures (:mod:`~mass_rl.evaluation.show_map`,
:mod:`~mass_rl.evaluation.show_agent`) and the videos
(:mod:`~mass_rl.evaluation.video`) draw a map the same way: each voxel column
of the map's grid takes the most likely class of its voxels above the floor
layer; a column with floor voxels only is seen free floor; a column without
voxels was never seen.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.patches import Patch

from envs.show import FREE_FLOOR, class_colors, class_handles
from mass_rl.mapping import SemanticVoxelMap

__all__ = [
    "BAND",
    "FREE_SEEN",
    "UNSEEN",
    "draw_top_down",
    "map_legend",
    "top_down_classes",
    "top_down_rgb",
]

# The seen free floor takes the plan's free-floor colour (envs.show); the never seen, a dark
# grey: darker than structure's grey and unlike any class colour.
FREE_SEEN = FREE_FLOOR[:3]
UNSEEN = (0.22, 0.22, 0.25)
BAND = (0.025, 2.5)  # metres: voxel centres above the floor layer, below the ceiling


def top_down_classes(vmap: SemanticVoxelMap) -> tuple[np.ndarray, np.ndarray]:
    """Per voxel column of the map's grid: its most likely class above the floor, and if seen.

    The class is that of :meth:`SemanticVoxelMap.top_down`'s argmax over the
    same height band (``BAND``) at the voxel size, computed from the voxels
    directly: a video draws this once per frame, in a few milliseconds where
    the whole plan of class maxima takes ten times that.

    Args:
        vmap: the map.

    Returns:
        ``classes``: int64 ``(X, Y)``, -1 where no voxel lies in the band;
        ``seen``: bool ``(X, Y)``, a voxel at any height (the floor included).

    Examples:
        >>> classes, seen = top_down_classes(SemanticVoxelMap(num_classes=3))
        >>> classes.shape, int(classes.max()), bool(seen.any())
        ((320, 320), -1, False)
    """
    nx, ny = vmap.grid.shape[:2]
    indices = vmap.indices.cpu().numpy()
    flat = indices[:, 0] * ny + indices[:, 1]
    seen = np.zeros(nx * ny, bool)
    seen[flat] = True
    z = vmap.centers[:, 2].cpu().numpy()
    band = (z >= BAND[0]) & (z < BAND[1])
    value, best = (t.cpu().numpy() for t in vmap.probs[band].max(1))
    flat = flat[band]
    # Per column the voxel of the highest probability wins, the lowest class on ties (argmax).
    order = np.lexsort((-best, value, flat))
    flat, best = flat[order], best[order]
    last = np.ones(len(flat), bool)  # the last voxel of each column's run
    last[:-1] = flat[1:] != flat[:-1]
    classes = np.full(nx * ny, -1, np.int64)
    classes[flat[last]] = best[last]
    return classes.reshape(nx, ny), seen.reshape(nx, ny)


def top_down_rgb(
    vmap: SemanticVoxelMap, *, window: Sequence[float] | None = None
) -> tuple[np.ndarray, tuple[float, float, float, float], list[int]]:
    """The map seen from above, as an image: class colours, seen floor, unseen.

    Args:
        vmap: the map.
        window: keyword-only; ``(x_min, x_max, y_min, y_max)`` metres of the
            map's frame to show (default: the whole grid).

    Returns:
        ``image``: float ``(rows, columns, 3)``, north (+y) up, for
        ``imshow(origin="upper")``; ``extent``: its ``(x_min, x_max, y_min,
        y_max)`` in metres; ``classes``: the classes shown, most cells first.
    """
    classes, seen = top_down_classes(vmap)
    cell, (lx, ly, _) = vmap.grid.voxel_size, vmap.grid.lower
    nx, ny = classes.shape
    i0, i1, j0, j1 = 0, nx, 0, ny
    if window is not None:
        x0, x1, y0, y1 = window
        i0, i1 = _cell_range(x0, x1, lx, cell, nx)
        j0, j1 = _cell_range(y0, y1, ly, cell, ny)
    classes, seen = classes[i0:i1, j0:j1], seen[i0:i1, j0:j1]
    colors = class_colors()
    empty = np.where(seen[..., None], FREE_SEEN, UNSEEN)
    image = np.where(classes[..., None] >= 0, colors[classes.clip(0)], empty)
    counts = np.bincount(classes[classes >= 0], minlength=len(colors))
    shown = [int(c) for c in np.argsort(-counts, kind="stable") if counts[c] > 0]
    extent = (lx + i0 * cell, lx + i1 * cell, ly + j0 * cell, ly + j1 * cell)
    return image.transpose(1, 0, 2)[::-1], extent, shown


def _cell_range(low: float, high: float, origin: float, cell: float, n: int) -> tuple[int, int]:
    """The cells ``[first, end)`` of a grid axis covering ``[low, high]`` metres, clipped."""
    eps = 1e-6  # a window edge on a cell edge, give or take rounding, takes no extra cell
    first = int(np.clip(np.floor((low - origin) / cell + eps), 0, n))
    return first, int(np.clip(np.ceil((high - origin) / cell - eps), first, n))


def draw_top_down(ax, vmap: SemanticVoxelMap) -> tuple:
    """Draw :func:`top_down_rgb` of the whole map on ``ax``, in the map's own metres.

    Args:
        ax: a matplotlib axes.
        vmap: the map.

    Returns:
        The image artist and the classes drawn, most cells first.
    """
    image, extent, classes = top_down_rgb(vmap)
    shown = ax.imshow(image, extent=extent, origin="upper", interpolation="nearest")
    return shown, classes


def map_legend(classes: Sequence[int], *, limit: int = 24) -> dict[str, list]:
    """Legend sections of a top-down map: what its cell colours mean.

    Args:
        classes: the classes drawn (e.g. :func:`draw_top_down`'s), in legend order.
        limit: keyword-only; at most this many class entries.

    Returns:
        ``heading -> entries``, for :func:`envs.show.side_legend`.
    """
    cells = [
        Patch(facecolor=FREE_SEEN, edgecolor="0.6", label="seen floor, nothing above"),
        Patch(facecolor=UNSEEN, edgecolor="0.6", label="never seen"),
    ]
    return {
        "map cells (top-down, most likely class)": cells,
        "classes, most cells first": class_handles(classes, limit=limit),
    }
