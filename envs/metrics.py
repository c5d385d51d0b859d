"""RoomR's rearrangement metrics: pose comparison, energy and episode scores.

This is a faithful port of the AI2-THOR Rearrangement Challenge metrics
(``allenai/ai2thor-rearrangement``: ``iou_box_3d``, ``compare_poses``,
``are_poses_equal``, ``pose_difference_energy`` and the unshuffle task's
metrics), written against :class:`envs.poses.ObjectPose`.

Two RoomR quirks are kept on purpose:

* the energy of a boxed object is 0 exactly when IoU >= 0.5, while pose
  equality needs IoU > 0.5, so an IoU of exactly 0.5 is "unequal" but has
  zero energy;
* the energy ignores openness for pickupable openables (laptop, book, box),
  while pose equality does not.

Episode metrics count an object as misplaced when its energy is > 0 (RoomR's
definition); :func:`misplaced_names` instead lists the objects whose pose is
not equal (:func:`poses_equal`), which is what the snap-drop success test and
the expert use. The two differ only through the quirks above.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from envs.poses import ObjectPose, obb_corners

__all__ = [
    "IOU_THRESHOLD",
    "METRIC_NAMES",
    "OPENNESS_THRESHOLD",
    "POSITION_BARRIER",
    "PoseComparison",
    "compare_poses",
    "iou_box_3d",
    "misplaced_names",
    "object_energy",
    "poses_equal",
    "rearrangement_metrics",
    "rotation_distance_deg",
    "total_energy",
    "walkthrough_metrics",
]

IOU_THRESHOLD: float = 0.5
"""Poses are equal when IoU > this; the IoU energy term reaches 0 at it."""

OPENNESS_THRESHOLD: float = 0.2
"""Poses are equal when the openness difference is <= this."""

POSITION_BARRIER: float = 2.0
"""Corner distance (metres) at which the position energy term saturates at 1."""

_SMALL_MOVE_POSITION: float = 1e-2
_SMALL_MOVE_ROTATION_DEG: float = 10.0
_INSIDE_TOL: float = 1e-3
_GRID_N: int = 13
_ROTVEC_TO_DEG: float = 180.0 / (2.0 * math.pi)

# Indices, in ``obb_corners`` order (x-major signs), of the corners adjacent to
# corner 0 = (-1, -1, -1): along the local x, y and z axes.
_EDGE_CORNERS: tuple[int, int, int] = (4, 2, 1)


def _unit_grid(n: int) -> np.ndarray:
    """Cell-centred ``n**3`` grid in the unit cube (RoomR's ``uniform_box_points``), (3, n**3).

    Stored coordinate-major (one contiguous row per axis) so that the per-axis
    inside tests in :func:`iou_box_3d` run on contiguous rows.
    """
    start = 1.0 / (2 * n)
    lin = np.linspace(start, 1.0 - start, num=n)
    gx, gy, gz = np.meshgrid(lin, lin, lin, indexing="ij")
    grid = np.stack((gx.ravel(), gy.ravel(), gz.ravel()), axis=0)
    grid.setflags(write=False)
    return grid


_UNIT_GRID_T: np.ndarray = _unit_grid(_GRID_N)
_EYE3: np.ndarray = np.eye(3)


def _check_corners(corners: np.ndarray, which: str) -> np.ndarray:
    arr = np.asarray(corners, dtype=float)
    if arr.shape != (8, 3):
        raise ValueError(
            f"{which}: expected box corners of shape (8, 3) (the order of "
            f"envs.poses.obb_corners), got shape {arr.shape}"
        )
    return arr


def _box_frame(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Origin corner, edge vectors (rows) and edge lengths of a box, or None if degenerate."""
    origin = corners[0]
    edges = corners[list(_EDGE_CORNERS)] - origin
    lengths = np.sqrt(np.einsum("ij,ij->i", edges, edges))
    if not (np.all(np.isfinite(lengths)) and np.all(lengths > 1e-12)):
        return None
    units = edges / lengths[:, None]
    if not np.abs(units @ units.T - _EYE3).max() <= 1e-6:  # also rejects NaN
        return None
    return origin, edges, lengths


def iou_box_3d(corners_a: np.ndarray, corners_b: np.ndarray) -> float:
    """RoomR's sampled estimate of the IoU of two oriented boxes.

    ``13**3`` cell-centred grid points are placed inside box b and expressed in
    box a's frame (origin at a's first corner, axes along its edges); the
    fraction falling inside box a (with a 1e-3 tolerance, ``-tol < p <= len + tol``
    per axis, as in RoomR) times vol_b estimates the intersection ``I``, and
    ``IoU = I / (vol_a + vol_b - I)``. The estimate is not symmetric in its
    arguments. Any failure (degenerate or non-rectangular box, non-finite
    values) gives 0, as in RoomR.

    Args:
        corners_a: ``(8, 3)`` corners of box a in :func:`envs.poses.obb_corners`
            order (sign patterns ``(-,-,-), (-,-,+), (-,+,-), ...``, x-major).
        corners_b: ``(8, 3)`` corners of box b, same order.

    Returns:
        The IoU estimate in ``[0, 1]``.

    Raises:
        ValueError: if either array is not of shape ``(8, 3)``.

    Examples:
        >>> from envs.poses import ObjectPose, obb_corners
        >>> cube = ObjectPose("c", "box", (0, 0, 0), (0, 0, 0, 1), (0.5, 0.5, 0.5), None, True)
        >>> iou_box_3d(obb_corners(cube), obb_corners(cube))
        1.0
    """
    a = _check_corners(corners_a, "corners_a")
    b = _check_corners(corners_b, "corners_b")
    frame_a = _box_frame(a)
    frame_b = _box_frame(b)
    if frame_a is None or frame_b is None:
        return 0.0
    origin_a, edges_a, len_a = frame_a
    origin_b, edges_b, len_b = frame_b
    units_a = edges_a / len_a[:, None]  # rows: a's unit axes
    # Grid point p = origin_b + u @ edges_b; its coordinates in a's frame are
    # units_a @ (p - origin_a). Computed for all points at once, shape (3, N).
    points = (units_a @ edges_b.T) @ _UNIT_GRID_T
    points += (units_a @ (origin_b - origin_a))[:, None]
    inside = points > -_INSIDE_TOL
    inside &= points <= (len_a + _INSIDE_TOL)[:, None]
    n_inside = np.count_nonzero(inside[0] & inside[1] & inside[2])
    vol_a = float(np.prod(len_a))
    vol_b = float(np.prod(len_b))
    intersection = vol_b * n_inside / points.shape[1]
    union = vol_a + vol_b - intersection
    if not (math.isfinite(union) and union > 0.0):
        return 0.0
    return float(intersection / union)


def rotation_distance_deg(
    q_goal: Sequence[float] | np.ndarray, q_cur: Sequence[float] | np.ndarray
) -> float:
    """AllenAct's ``angle_between_rotations`` between two orientations.

    The absolute components of the rotation vector of ``R_goal * R_cur^-1`` are
    summed and scaled by ``180 / (2 pi)``: half the L1 norm of the rotation
    vector, in degrees. A pure 90 degree yaw therefore gives 45.

    Args:
        q_goal: goal orientation as a quaternion ``(x, y, z, w)``.
        q_cur: current orientation as a quaternion ``(x, y, z, w)``.

    Returns:
        The distance in degrees, ``>= 0``.

    Examples:
        >>> yaw90 = (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4))
        >>> round(rotation_distance_deg((0, 0, 0, 1), yaw90), 6)
        45.0
    """
    rel = Rotation.from_quat(q_goal) * Rotation.from_quat(q_cur).inv()
    return float(np.abs(rel.as_rotvec()).sum() * _ROTVEC_TO_DEG)


@dataclass(frozen=True)
class PoseComparison:
    """How a current pose differs from a goal pose (RoomR's ``compare_poses``).

    Args:
        iou: box IoU, ``None`` for objects without a box or when broken.
        openness_diff: ``|openness_goal - openness_current|``, ``None`` for
            non-openables or when broken.
        position_distance: Euclidean distance between box centres, ``None``
            for objects without a box or when broken.
        broken: whether the current pose is broken.
    """

    iou: float | None
    openness_diff: float | None
    position_distance: float | None
    broken: bool


_BROKEN = PoseComparison(iou=None, openness_diff=None, position_distance=None, broken=True)


def _check_compatible(goal: ObjectPose, current: ObjectPose) -> None:
    if goal.object_type != current.object_type:
        raise ValueError(
            f"cannot compare poses of different types: goal {goal.name!r} is "
            f"{goal.object_type!r}, current {current.name!r} is {current.object_type!r}"
        )
    if (goal.half_extents is None) != (current.half_extents is None):
        raise ValueError(
            f"{goal.name!r}: exactly one of the goal and current poses has a box "
            f"(goal half_extents={goal.half_extents}, current={current.half_extents})"
        )
    if (goal.openness is None) != (current.openness is None):
        raise ValueError(
            f"{goal.name!r}: exactly one of the goal and current poses has an openness "
            f"(goal={goal.openness}, current={current.openness})"
        )


def _compare(
    goal: ObjectPose, current: ObjectPose
) -> tuple[PoseComparison, np.ndarray | None, np.ndarray | None]:
    """``compare_poses`` plus the two corner arrays (None when not computed)."""
    if current.broken:
        return _BROKEN, None, None
    _check_compatible(goal, current)
    corners_g = corners_c = None
    if goal.half_extents is None:
        iou = position_distance = None
    else:
        d = np.subtract(goal.position, current.position, dtype=float)
        position_distance = float(math.sqrt(float(d @ d)))
        if (
            position_distance < _SMALL_MOVE_POSITION
            and rotation_distance_deg(goal.rotation, current.rotation) < _SMALL_MOVE_ROTATION_DEG
        ):
            iou = 1.0
        else:
            corners_g = obb_corners(goal)
            corners_c = obb_corners(current)
            try:
                iou = iou_box_3d(corners_g, corners_c)
            except (ValueError, ArithmeticError):
                iou = 0.0
    if goal.openness is None:
        openness_diff = None
    else:
        openness_diff = abs(float(goal.openness) - float(current.openness))
    comparison = PoseComparison(
        iou=iou, openness_diff=openness_diff, position_distance=position_distance, broken=False
    )
    return comparison, corners_g, corners_c


def compare_poses(goal: ObjectPose, current: ObjectPose) -> PoseComparison:
    """Compare a current pose to its goal pose, as RoomR's ``compare_poses``.

    A broken current pose gives all-``None`` fields with ``broken=True``. The
    goal's ``broken`` flag is ignored (RoomR treats broken goal objects as
    unbroken). For boxed objects, if the centres are within 0.01 m and
    :func:`rotation_distance_deg` is below 10, the IoU is set to 1 without
    sampling; otherwise :func:`iou_box_3d` ``(goal, current)`` estimates it.

    Args:
        goal: the goal pose.
        current: the current pose of the same object.

    Returns:
        The comparison.

    Raises:
        ValueError: if the poses are of different types, or only one of them
            has a box or an openness (inconsistent data; RoomR would crash or
            silently score IoU 0 there).

    Examples:
        >>> p = ObjectPose("m", "mug", (0, 0, 0), (0, 0, 0, 1), (0.05, 0.05, 0.05), None, True)
        >>> compare_poses(p, p).iou
        1.0
    """
    return _compare(goal, current)[0]


def poses_equal(goal: ObjectPose, current: ObjectPose) -> bool:
    """RoomR's pose equality: (IoU None or > 0.5) and (openness diff None or <= 0.2).

    Args:
        goal: the goal pose.
        current: the current pose of the same object.

    Returns:
        Whether the poses are equal; a broken current pose is never equal.

    Raises:
        ValueError: as :func:`compare_poses`.

    Examples:
        >>> p = ObjectPose("c", "cabinet", (0, 0, 0), (0, 0, 0, 1), None, 0.0, False)
        >>> q = ObjectPose("c", "cabinet", (0, 0, 0), (0, 0, 0, 1), None, 0.2, False)
        >>> poses_equal(p, q)
        True
    """
    if current.broken:
        return False
    c = compare_poses(goal, current)
    return (c.iou is None or c.iou > IOU_THRESHOLD) and (
        c.openness_diff is None or c.openness_diff <= OPENNESS_THRESHOLD
    )


def _identical(a: ObjectPose, b: ObjectPose) -> bool:
    """Field-wise equality; False (not an error) when fields hold numpy arrays."""
    try:
        return bool(a == b)
    except ValueError:  # array fields: truth value of an array is ambiguous
        return False


def object_energy(goal: ObjectPose, current: ObjectPose) -> float:
    """RoomR's ``pose_difference_energy`` of one object, in ``[0, 1]``.

    * Broken current pose: 1.
    * Pickupable or not openable: ``0.5 * max(1 - IoU / 0.5, 0) + 0.5 * E_pos``,
      with ``E_pos = 0`` if IoU > 0, else ``min(d_min / 2.0, 1)``, ``d_min``
      the minimum distance over the 64 pairs of goal and current box corners.
      Openness is ignored here, even for pickupable openables.
    * Non-pickupable openable: 1 if the openness difference > 0.2, else 0.

    The pickupable flag is read from the goal pose, as in RoomR.

    Args:
        goal: the goal pose (or the reference pose, e.g. the unshuffle start).
        current: the current pose of the same object.

    Returns:
        The energy; 0 means "in place" for the episode metrics.

    Raises:
        ValueError: as :func:`compare_poses`, or for an object that is neither
            openable nor boxed (it cannot be scored).

    Examples:
        >>> p = ObjectPose("m", "mug", (0, 0, 0), (0, 0, 0, 1), (0.05, 0.05, 0.05), None, True)
        >>> q = ObjectPose("m", "mug", (9, 0, 0), (0, 0, 0, 1), (0.05, 0.05, 0.05), None, True)
        >>> object_energy(p, q)
        1.0
    """
    if current.broken:
        return 1.0
    if _identical(goal, current):  # IoU 1 (small-move shortcut), openness diff 0
        if goal.half_extents is None and goal.openness is None:
            raise ValueError(f"{goal.name!r} has neither a box nor an openness")
        return 0.0
    comparison, corners_g, corners_c = _compare(goal, current)
    if goal.pickupable or comparison.openness_diff is None:
        iou = comparison.iou
        if iou is None:
            raise ValueError(f"{goal.name!r} has neither a box nor an openness")
        iou_energy = max(1.0 - iou / IOU_THRESHOLD, 0.0)
        if iou > 0:
            position_energy = 0.0
        else:
            if corners_g is None:
                corners_g, corners_c = obb_corners(goal), obb_corners(current)
            diff = corners_g[:, None, :] - corners_c[None, :, :]
            d_min = math.sqrt(float(np.einsum("ijk,ijk->ij", diff, diff).min()))
            position_energy = min(d_min / POSITION_BARRIER, 1.0)
        return 0.5 * iou_energy + 0.5 * position_energy
    return 1.0 if comparison.openness_diff > OPENNESS_THRESHOLD else 0.0


def _by_name(poses: Sequence[ObjectPose], which: str) -> dict[str, ObjectPose]:
    out: dict[str, ObjectPose] = {}
    for p in poses:
        if p.name in out:
            raise ValueError(f"{which} has more than one pose named {p.name!r}")
        out[p.name] = p
    return out


def _match(
    goal: Sequence[ObjectPose], **others: Sequence[ObjectPose]
) -> tuple[list[str], dict[str, ObjectPose], list[dict[str, ObjectPose]]]:
    """Goal names (in goal order), goal by name, and each other set by name, checked equal."""
    goal_map = _by_name(goal, "goal")
    names = list(goal_map)
    name_set = set(names)
    maps = []
    for which, poses in others.items():
        m = _by_name(poses, which)
        if m.keys() != name_set:
            missing = sorted(name_set - m.keys())
            extra = sorted(m.keys() - name_set)
            raise ValueError(
                f"object names of {which} differ from goal: missing {missing}, extra {extra}"
            )
        maps.append(m)
    return names, goal_map, maps


def total_energy(goal: Sequence[ObjectPose], current: Sequence[ObjectPose]) -> float:
    """Sum of :func:`object_energy` over objects matched by name.

    Args:
        goal: goal poses, one per scored object.
        current: current poses of the same objects, any order.

    Returns:
        The total energy (0 when everything is in place).

    Raises:
        ValueError: if the two sets of names differ (the message names them).

    Examples:
        >>> p = ObjectPose("m", "mug", (0, 0, 0), (0, 0, 0, 1), (0.05, 0.05, 0.05), None, True)
        >>> total_energy([p], [p])
        0.0
    """
    names, g, (c,) = _match(goal, current=current)
    return float(sum(object_energy(g[n], c[n]) for n in names))


def misplaced_names(goal: Sequence[ObjectPose], current: Sequence[ObjectPose]) -> list[str]:
    """Names of the objects whose current pose is not equal to the goal (:func:`poses_equal`).

    Args:
        goal: goal poses, one per scored object.
        current: current poses of the same objects, any order.

    Returns:
        The names, in goal order.

    Raises:
        ValueError: if the two sets of names differ (the message names them).

    Examples:
        >>> p = ObjectPose("c", "cabinet", (0, 0, 0), (0, 0, 0, 1), None, 0.0, False)
        >>> q = ObjectPose("c", "cabinet", (0, 0, 0), (0, 0, 0, 1), None, 0.9, False)
        >>> misplaced_names([p], [q])
        ['c']
    """
    names, g, (c,) = _match(goal, current=current)
    return [n for n in names if not poses_equal(g[n], c[n])]


#: Every metric :meth:`envs.RearrangeSim.episode_metrics` reports, in a fixed order.
METRIC_NAMES: tuple[str, ...] = (
    "success",
    "prop_fixed",
    "prop_fixed_strict",
    "num_initially_misplaced",
    "num_fixed",
    "num_misplaced",
    "num_newly_misplaced",
    "start_energy",
    "end_energy",
    "energy_prop",
    "prop_misplaced",
    "change_energy",
    "num_changed",
    "num_broken",
    "prop_obj_seen",
    "prop_visited",
    "prop_changed_seen_walkthrough",
    "prop_changed_seen_unshuffle",
)


def rearrangement_metrics(
    goal: Sequence[ObjectPose], start: Sequence[ObjectPose], end: Sequence[ObjectPose]
) -> dict[str, float]:
    """RoomR's unshuffle episode metrics.

    With ``s_i = E(goal, start)`` and ``e_i = E(goal, end)`` (:func:`object_energy`),
    an object is misplaced when its energy is > 0:

    * ``start_energy`` / ``end_energy``: sums of ``s_i`` / ``e_i``;
    * ``success``: 1 if ``end_energy == 0``;
    * ``num_initially_misplaced`` = #{s>0}, ``num_misplaced`` = #{e>0},
      ``num_fixed`` = #{s>0} - #{s>0 and e>0}, ``num_newly_misplaced`` = #{s=0 and e>0};
    * ``prop_fixed`` = num_fixed / num_initially_misplaced, 1 if none was misplaced;
    * ``prop_fixed_strict``: prop_fixed if no object was newly misplaced, else 0;
    * ``prop_misplaced`` = num_misplaced / num_initially_misplaced (can exceed 1);
    * ``energy_prop`` = end_energy / start_energy;
    * ``change_energy`` = sum of ``E(start, end)``, ``num_changed`` = #{E(start, end) > 0};
    * ``num_broken``: broken objects at the end.

    RoomR omits ``prop_misplaced`` and ``energy_prop`` when their denominator is
    0; here the denominator is then taken as 1, so ``prop_misplaced`` is
    ``num_misplaced`` and ``energy_prop`` is ``end_energy`` (both 0 when nothing
    is misplaced at the end).

    Args:
        goal: goal (walkthrough) poses.
        start: poses at the start of the unshuffle phase.
        end: poses at the end of the episode.

    Returns:
        Exactly the keys ``success, prop_fixed, prop_fixed_strict,
        num_initially_misplaced, num_fixed, num_misplaced, num_newly_misplaced,
        start_energy, end_energy, energy_prop, prop_misplaced, change_energy,
        num_changed, num_broken``, all Python floats.

    Raises:
        ValueError: if the names of the three sets differ (the message lists the
            missing and extra names) or a set repeats a name.

    Examples:
        >>> p = ObjectPose("m", "mug", (0, 0, 0), (0, 0, 0, 1), (0.05, 0.05, 0.05), None, True)
        >>> q = ObjectPose("m", "mug", (9, 0, 0), (0, 0, 0, 1), (0.05, 0.05, 0.05), None, True)
        >>> m = rearrangement_metrics([p], [q], [p])
        >>> m["success"], m["prop_fixed_strict"], m["start_energy"]
        (1.0, 1.0, 1.0)
    """
    names, g, (s, e) = _match(goal, start=start, end=end)
    start_e = np.array([object_energy(g[n], s[n]) for n in names], dtype=float)
    end_e = np.array([object_energy(g[n], e[n]) for n in names], dtype=float)
    change_e = np.array([object_energy(s[n], e[n]) for n in names], dtype=float)

    start_mis = start_e > 0.0
    end_mis = end_e > 0.0
    start_energy = float(start_e.sum())
    end_energy = float(end_e.sum())
    num_init = int(start_mis.sum())
    num_mis = int(end_mis.sum())
    num_fixed = num_init - int((start_mis & end_mis).sum())
    num_new = int((end_mis & ~start_mis).sum())
    prop_fixed = 1.0 if num_init == 0 else num_fixed / num_init

    return {
        "success": float(end_energy == 0.0),
        "prop_fixed": float(prop_fixed),
        "prop_fixed_strict": float(prop_fixed) if num_new == 0 else 0.0,
        "num_initially_misplaced": float(num_init),
        "num_fixed": float(num_fixed),
        "num_misplaced": float(num_mis),
        "num_newly_misplaced": float(num_new),
        "start_energy": start_energy,
        "end_energy": end_energy,
        "energy_prop": end_energy / start_energy if start_energy > 0.0 else end_energy,
        "prop_misplaced": float(num_mis / num_init if num_init > 0 else num_mis),
        "change_energy": float(change_e.sum()),
        "num_changed": float((change_e > 0.0).sum()),
        "num_broken": float(sum(e[n].broken for n in names)),
    }


def walkthrough_metrics(
    *, seen: Collection[str], scored: Collection[str], visited_cells: int, reachable_cells: int
) -> dict[str, float]:
    """RoomR's walkthrough-phase metrics.

    Args:
        seen: names of the objects the agent saw (names outside ``scored`` are
            ignored).
        scored: names of the scored (pickupable or openable) objects.
        visited_cells: number of distinct reachable grid cells visited.
        reachable_cells: number of reachable grid cells.

    Returns:
        ``prop_obj_seen`` (share of ``scored`` that was seen; 1.0 if ``scored``
        is empty) and ``prop_visited`` (``visited_cells / reachable_cells``).

    Raises:
        ValueError: if ``reachable_cells <= 0``, ``visited_cells < 0`` or
            ``visited_cells > reachable_cells``.

    Examples:
        >>> walkthrough_metrics(seen={"a"}, scored={"a", "b"}, visited_cells=3, reachable_cells=12)
        {'prop_obj_seen': 0.5, 'prop_visited': 0.25}
    """
    if reachable_cells <= 0:
        raise ValueError(f"reachable_cells must be > 0, got {reachable_cells}")
    if visited_cells < 0:
        raise ValueError(f"visited_cells must be >= 0, got {visited_cells}")
    if visited_cells > reachable_cells:
        raise ValueError(
            f"visited_cells ({visited_cells}) exceeds reachable_cells ({reachable_cells})"
        )
    scored_set = set(scored)
    prop_seen = len(scored_set.intersection(seen)) / len(scored_set) if scored_set else 1.0
    return {
        "prop_obj_seen": float(prop_seen),
        "prop_visited": float(visited_cells / reachable_cells),
    }


def changed_seen_metrics(
    seen_by_phase: Sequence[Collection[str]], *, changed: Collection[str]
) -> dict[str, float]:
    """How much of what must be rearranged each phase saw (not a RoomR metric).

    Args:
        seen_by_phase: per phase (walkthrough, unshuffle), the names of the objects seen.
        changed: keyword-only; the names the shuffle changed (moved pickupables and
            openables whose openness changed).

    Returns:
        ``prop_changed_seen_walkthrough`` and ``prop_changed_seen_unshuffle``: the share
        of ``changed`` seen in that phase (1.0 when nothing changed).

    Examples:
        >>> changed_seen_metrics([{"mug", "bed"}, set()], changed=["mug", "book"])
        {'prop_changed_seen_walkthrough': 0.5, 'prop_changed_seen_unshuffle': 0.0}
    """
    want = set(changed)
    names = ("walkthrough", "unshuffle")
    return {
        f"prop_changed_seen_{name}": len(want & set(seen)) / len(want) if want else 1.0
        for name, seen in zip(names, seen_by_phase, strict=True)
    }
