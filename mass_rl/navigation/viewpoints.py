"""Navigation goals: a cell with an optional heading, pitch and posture, and views of a point.

RoomR counts an object as visible when it is in view and its centre lies
within 1.5 m of the camera (``envs.sim.world.VISIBILITY_DISTANCE``).
:func:`viewpoints` lists, for a target point, the cells from which some pose
meets the distance and has the point in view, each with the pose that puts
it nearest the image centre; the planner then goes to the nearest reachable
one. :func:`viewpoints` does not test occlusion: a viewpoint says where the
point *could* be seen from if nothing stands in between; :func:`in_sight`
tests that against a map.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from envs.scenes.layout import GRID_STEP
from envs.sim.camera import NEAR, Camera
from envs.sim.world import CAMERA_HEIGHTS, PITCHES, VISIBILITY_DISTANCE
from mass_rl.mapping import SemanticVoxelMap
from mass_rl.navigation.lattice import Cell, LatticePose

__all__ = ["Viewpoint", "in_sight", "viewpoints"]

_POSTURES = (True, False)  # standing, crouching: the order of preference


@dataclass(frozen=True)
class Viewpoint:
    """A goal for the follower: a cell, and optionally the heading, pitch and posture there.

    Args:
        cell: the lattice cell to stand on.
        yaw_index: heading in quarter turns counter-clockwise from the start
            heading (0..3), or ``None`` for any.
        pitch_index: index into ``envs.sim.world.PITCHES`` (0..3, larger looks
            further down), or ``None`` for any.
        standing: the posture, or ``None`` for either.

    Raises:
        ValueError: for a cell that is not two integers or an index out of range.

    Examples:
        >>> goal = Viewpoint((2, 0), yaw_index=1)
        >>> goal.satisfied_by(LatticePose((2, 0), 1, 1, True))
        True
    """

    cell: Cell
    yaw_index: int | None = None
    pitch_index: int | None = None
    standing: bool | None = None

    def __post_init__(self) -> None:
        cell = tuple(self.cell) if isinstance(self.cell, Sequence | np.ndarray) else ()
        if len(cell) != 2 or not all(isinstance(c, int | np.integer) for c in cell):
            raise ValueError(f"cell must be two integers (u, v), got {self.cell!r}")
        object.__setattr__(self, "cell", (int(cell[0]), int(cell[1])))
        if self.yaw_index is not None and self.yaw_index not in range(4):
            raise ValueError(
                f"yaw_index must be 0..3 (quarter turns) or None, got {self.yaw_index!r}"
            )
        if self.pitch_index is not None and self.pitch_index not in range(len(PITCHES)):
            raise ValueError(
                f"pitch_index must be 0..{len(PITCHES) - 1} (into PITCHES) or None,"
                f" got {self.pitch_index!r}"
            )

    def eye(self, *, step: float = GRID_STEP) -> np.ndarray:
        """``(3,)`` the camera position on this cell, relative frame (standing unless crouching).

        Examples:
            >>> Viewpoint((2, 0), standing=False).eye().tolist()
            [0.5, 0.0, 0.9]
        """
        height = CAMERA_HEIGHTS[self.standing is not False]
        return np.array([self.cell[0] * step, self.cell[1] * step, height])

    def satisfied_by(self, pose: LatticePose) -> bool:
        """Whether ``pose`` stands on the cell with every constrained heading, pitch and posture."""
        return (
            pose.cell == self.cell
            and self.yaw_index in (None, pose.yaw_index)
            and self.pitch_index in (None, pose.pitch_index)
            and self.standing in (None, pose.standing)
        )


def viewpoints(
    point: Sequence[float],
    *,
    max_distance: float = VISIBILITY_DISTANCE,
    step: float = GRID_STEP,
    fov_deg: float = 90.0,
) -> list[Viewpoint]:
    """Lattice poses that see ``point`` nearest the image centre, within ``max_distance``.

    For each cell within reach, every heading, pitch and posture is tried: a
    pose counts when the eye is within ``max_distance`` of the point and the
    point projects inside a square image of ``fov_deg`` (the benchmark
    camera). Standing is preferred (it needs no action); among the poses of
    that posture the one putting the point nearest the image centre wins.

    Args:
        point: ``(x, y, z)`` in the relative frame (z: height above the floor), metres.
        max_distance: reach, eye to point, metres (RoomR: 1.5).
        step: lattice spacing, metres.
        fov_deg: the camera's field of view, degrees, in (0, 180).

    Returns:
        One viewpoint per cell, in ascending cell order; empty if none is in reach.

    Raises:
        ValueError: for a point that is not 3 finite numbers, a non-positive
            distance or step, or a field of view outside (0, 180).

    Examples:
        >>> views = viewpoints((1.0, 0.0, 0.8))  # on a table 1 m ahead
        >>> Viewpoint((1, 0), yaw_index=0, pitch_index=2, standing=True) in views
        True
        >>> [v for v in viewpoints((1.0, 0.0, 0.05)) if v.cell == (0, 0)]  # on the floor
        [Viewpoint(cell=(0, 0), yaw_index=0, pitch_index=2, standing=False)]
    """
    target = np.asarray(point, dtype=np.float64)
    if target.shape != (3,) or not np.isfinite(target).all():
        raise ValueError(f"point must be 3 finite numbers (x, y, z), got {point!r}")
    if not (max_distance > 0 and step > 0):
        raise ValueError(
            f"max_distance and step must be positive metres, got {max_distance!r}, {step!r}"
        )
    if not 0 < fov_deg < 180:
        raise ValueError(f"fov_deg must be in (0, 180) degrees, got {fov_deg!r}")
    cells = _cells_within(target[:2], max_distance, step)
    score = _centrality(cells * step, target, max_distance, math.tan(math.radians(fov_deg) / 2))
    found = []
    for cell, scores in zip(cells.tolist(), score, strict=True):
        for posture, standing in enumerate(_POSTURES):
            if np.isfinite(scores[posture]).any():
                yaw, pitch = np.unravel_index(np.argmin(scores[posture]), scores[posture].shape)
                found.append(Viewpoint(tuple(cell), int(yaw), int(pitch), standing))
                break
    return found


def in_sight(
    vmap: SemanticVoxelMap,
    views: Sequence[Viewpoint],
    point: Sequence[float],
    *,
    clearance: float = 0.1,
    step: float = GRID_STEP,
) -> np.ndarray:
    """Which views see ``point`` past the map's occupied voxels (a ray test through the map).

    The segment from each view's eye to the point is sampled every half
    voxel; a view is clear when no sample but those within ``clearance`` of
    the point (the target's own voxels and what it stands on) lies in an
    occupied voxel. Unseen space counts as free, as everywhere in navigation.

    Args:
        vmap: the map to test against, in the same relative frame as ``point``.
        views: the candidate viewpoints.
        point: ``(x, y, z)``, metres.
        clearance: keyword-only; metres before the point that are not tested.
        step: keyword-only; lattice spacing, metres.

    Returns:
        bool ``(len(views),)``.

    Examples:
        >>> from mass_rl.mapping import SemanticVoxelMap
        >>> in_sight(SemanticVoxelMap(), [Viewpoint((0, 0))], (1.0, 0.0, 0.5)).tolist()
        [True]
    """
    target = np.asarray(point, dtype=np.float64)
    eyes = np.array([v.eye(step=step) for v in views]).reshape(-1, 3)
    length = np.linalg.norm(target - eyes, axis=1)
    samples = max(1, math.ceil(length.max(initial=0.0) / (vmap.grid.voxel_size / 2)))
    # Fractions along each segment, stopping ``clearance`` short of the point.
    reach = np.clip(1.0 - clearance / np.maximum(length, 1e-9), 0.0, 1.0)
    fractions = np.linspace(0.0, 1.0, samples)[None] * reach[:, None]
    points = eyes[:, None] + fractions[..., None] * (target - eyes)[:, None]
    blocked = vmap.occupied(points.reshape(-1, 3)).numpy().reshape(len(eyes), samples)
    return ~blocked.any(axis=1)


def _cells_within(xy: np.ndarray, distance: float, step: float) -> np.ndarray:
    """int ``(N, 2)``: cells whose point lies within ``distance`` of ``xy`` in the plane."""
    low = np.ceil((xy - distance) / step).astype(int)
    high = np.floor((xy + distance) / step).astype(int)
    grid = np.stack(
        np.meshgrid(*(np.arange(a, b + 1) for a, b in zip(low, high, strict=True)), indexing="ij"),
        axis=-1,
    ).reshape(-1, 2)
    return grid[np.hypot(*(grid * step - xy).T) <= distance]


def _centrality(
    eyes_xy: np.ndarray, target: np.ndarray, max_distance: float, half_width: float
) -> np.ndarray:
    """``(N, posture, yaw, pitch)``: the point's distance from the image centre, normalised
    by the focal length (``inf`` where it is out of view or out of reach)."""
    eyes = np.empty((len(eyes_xy), len(_POSTURES), 3))
    eyes[..., :2] = eyes_xy[:, None]
    eyes[..., 2] = [CAMERA_HEIGHTS[standing] for standing in _POSTURES]
    offset = target - eyes
    # (yaw, pitch, camera axis: right / down / forward, xyz)
    axes = np.array([[Camera.axes(k * math.pi / 2, p) for p in PITCHES] for k in range(4)])
    right, down, depth = np.einsum("npk,ywak->anpyw", offset, axes)
    with np.errstate(divide="ignore", invalid="ignore"):
        x, y = right / depth, down / depth
    seen = (depth > NEAR) & (np.abs(x) <= half_width) & (np.abs(y) <= half_width)
    near = np.linalg.norm(offset, axis=-1) <= max_distance
    return np.where(seen & near[..., None, None], np.hypot(x, y), np.inf)
