"""Matching instances between the walkthrough and the unshuffle map.

Per pickupable class, instances whose bounding boxes overlap across the maps are
paired first: an object seen in the same place in both maps stayed put
(the benchmark moves objects clear of where they were), and pairing it by
colour alone could hand it to a look-alike across the room. Then the
Hungarian algorithm (:func:`scipy.optimize.linear_sum_assignment`)
pairs the other walkthrough and unshuffle instances at the least total cost: the
appearance cost plus a weak position prior. The appearance cost is
pluggable (:class:`AppearanceCost`: any callable from two instance lists
to a cost matrix), so image features can replace the default mean colour
distance. The prior, ``position_weight`` times the centroid distance in
metres, says that most objects stay put: it settles near-ties of appearance
(two same-type objects, fragments of one object, whose colours differ by
less than one object's colour varies between views) in favour of the
nearer partner, yet is too weak to keep a moved object from matching
itself. The ``max_cost`` gate applies to the appearance cost alone.

No instance is dropped silently: whatever is left unpaired comes back as an
:class:`Unmatched` with its reason:

- ``"absent"``: the other map has no instance of the class at all;
- ``"appearance"``: every instance of the class in the other map costs more
  than ``max_cost`` against it, so it is taken to be a different object,
  seen in this map only (e.g. a red mug seen only in the walkthrough, a
  blue one only in the unshuffle);
- ``"outnumbered"``: it had acceptable partners, but the assignment gave
  them to instances that fit them better.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
from scipy.optimize import linear_sum_assignment

from envs.classes import CLASS_KIND
from mass_rl.rearrange.instances import Instance

__all__ = [
    "AppearanceCost",
    "ColorDistance",
    "InstanceMatcher",
    "Match",
    "MatchResult",
    "Unmatched",
    "UnmatchedReason",
    "gated_assignment",
]

UnmatchedReason = Literal["absent", "outnumbered", "appearance"]
Phase = Literal["walkthrough", "unshuffle"]


def gated_assignment(cost: np.ndarray, allowed: np.ndarray) -> list[tuple[int, int]]:
    """Hungarian one-to-one pairs among the allowed ones: the most pairs, then the least cost.

    Args:
        cost: ``(n, m)`` finite costs.
        allowed: ``(n, m)`` bool, which pairs may be made.

    Returns:
        The ``(row, column)`` pairs, all allowed, by row.

    Examples:
        >>> cost = np.array([[0.1, 0.2], [0.3, 9.0]])
        >>> gated_assignment(cost, cost < 1)  # not (0, 0): that would leave row 1 alone
        [(0, 1), (1, 0)]
    """
    if not cost.size:
        return []
    # A disallowed pair costs more than all allowed ones together: most pairs first.
    rows, cols = linear_sum_assignment(np.where(allowed, cost, 1.0 + 2 * np.abs(cost).sum()))
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if allowed[r, c]]


class AppearanceCost(Protocol):
    """How unalike instances look: a ``(len(walkthrough), len(unshuffle))`` cost matrix.

    Costs must be finite; lower means more alike.
    """

    def __call__(
        self, walkthrough: Sequence[Instance], unshuffle: Sequence[Instance]
    ) -> np.ndarray: ...


class ColorDistance:
    """Euclidean distance between mean voxel colours (RGB in [0, 1], so at most sqrt(3)).

    Examples:
        >>> from envs import CLASS_INDEX
        >>> from mass_rl.mapping import VoxelGrid
        >>> from mass_rl.rearrange import instances_from_voxels
        >>> def blob(rgb):
        ...     voxels = [[0, 0, 0], [0, 0, 1]]
        ...     return instances_from_voxels(
        ...         voxels, CLASS_INDEX["cup"], grid=VoxelGrid(), colors=[rgb, rgb]
        ...     )[0]
        >>> ColorDistance()([blob((1, 0, 0))], [blob((1, 0, 0)), blob((0, 0, 0))]).round(3)
        array([[0., 1.]])
    """

    def __call__(
        self, walkthrough: Sequence[Instance], unshuffle: Sequence[Instance]
    ) -> np.ndarray:
        """The cost matrix (see the class docstring)."""
        a = np.array([i.color for i in walkthrough]).reshape(-1, 3)
        b = np.array([i.color for i in unshuffle]).reshape(-1, 3)
        return np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)


@dataclass(frozen=True, eq=False)
class Match:
    """A walkthrough instance paired with an unshuffle instance of the same class.

    Args:
        walkthrough: the instance in the walkthrough map (where it belongs).
        unshuffle: the instance in the unshuffle map (where it is now).
        cost: their appearance cost.
    """

    walkthrough: Instance
    unshuffle: Instance
    cost: float

    @property
    def distance(self) -> float:
        """How far the centroid moved between the maps, metres."""
        return float(np.linalg.norm(self.unshuffle.centroid - self.walkthrough.centroid))


@dataclass(frozen=True, eq=False)
class Unmatched:
    """An instance seen in one map only.

    Args:
        instance: the instance.
        phase: the map it is in, ``"walkthrough"`` or ``"unshuffle"``.
        reason: why it has no partner (see the module docstring).
    """

    instance: Instance
    phase: Phase
    reason: UnmatchedReason


@dataclass(frozen=True)
class MatchResult:
    """The outcome of matching two instance lists.

    Args:
        matches: the pairs, by class index.
        unmatched: every instance without a partner, by class index.
    """

    matches: tuple[Match, ...]
    unmatched: tuple[Unmatched, ...]


class InstanceMatcher:
    """Pairs the instances of the two maps, class by class (see the module docstring).

    Args:
        cost: keyword-only; the appearance cost (default :class:`ColorDistance`).
        max_cost: keyword-only; pairs whose appearance costs more are not
            matched (their instances come back as ``"appearance"``); ``None``
            disables the gate. Default 0.5: a red and a blue mug are about 1
            apart, while a small object's mean voxel colour, mixed with its
            background's, moved by up to 0.35 between views in the
            benchmark's rooms. (There, instances of one type jitter by up to
            0.12 per channel around the type's colour, so the gate cannot,
            and is not meant to, tell same-type instances apart.)
        position_weight: keyword-only; the prior's cost per metre of centroid
            distance (default 0.05: 2 m weigh 0.1, about the colour noise
            between views of one object; 0 matches on appearance alone).
        in_place_first: keyword-only; for pickupables, first pair the
            instances whose bounding boxes overlap (within the appearance
            gate, nearest centroids first): an object seen in the same place
            in both maps stayed put, whatever the colour noise says; the
            Hungarian then pairs the rest (default True). Furniture and
            openables never move: neighbouring drawers' boxes overlap, and an
            opened door's box grows into its neighbours', so they are left to
            the Hungarian.

    Raises:
        ValueError: for a negative or non-finite ``max_cost``.

    Examples:
        >>> from envs import CLASS_INDEX
        >>> from mass_rl.mapping import VoxelGrid
        >>> from mass_rl.rearrange import instances_from_voxels
        >>> def mug(i, rgb):
        ...     voxels = [[i, 0, 0], [i, 0, 1]]
        ...     return instances_from_voxels(
        ...         voxels, CLASS_INDEX["mug"], grid=VoxelGrid(), colors=[rgb, rgb]
        ...     )[0]
        >>> red, blue, navy = mug(0, (0.9, 0.1, 0.1)), mug(5, (0.1, 0.1, 0.9)), mug(9, (0, 0, 0.7))
        >>> result = InstanceMatcher()([red, blue, navy], [mug(20, (0.1, 0.1, 0.85))])
        >>> [m.walkthrough is blue for m in result.matches]
        [True]
        >>> [(u.instance is red, u.reason) for u in result.unmatched]
        [(True, 'appearance'), (False, 'outnumbered')]
    """

    def __init__(
        self,
        *,
        cost: AppearanceCost | None = None,
        max_cost: float | None = 0.5,
        position_weight: float = 0.05,
        in_place_first: bool = True,
    ):
        if max_cost is not None and not (np.isfinite(max_cost) and max_cost >= 0):
            raise ValueError(f"max_cost must be a finite cost >= 0 or None, got {max_cost!r}")
        if not (np.isfinite(position_weight) and position_weight >= 0):
            raise ValueError(
                f"position_weight must be a finite cost per metre >= 0, got {position_weight!r}"
            )
        self.cost = ColorDistance() if cost is None else cost
        self.max_cost = None if max_cost is None else float(max_cost)
        self.position_weight = float(position_weight)
        self.in_place_first = bool(in_place_first)

    def __call__(
        self, walkthrough: Sequence[Instance], unshuffle: Sequence[Instance]
    ) -> MatchResult:
        """Match the instances of the two maps.

        Args:
            walkthrough: the walkthrough map's instances.
            unshuffle: the unshuffle map's instances.

        Returns:
            The :class:`MatchResult`.

        Raises:
            ValueError: if the cost function returns a matrix of the wrong
                shape or with non-finite entries.
        """
        matches: list[Match] = []
        unmatched: list[Unmatched] = []
        for cls in sorted({i.class_index for i in (*walkthrough, *unshuffle)}):
            a = [i for i in walkthrough if i.class_index == cls]
            b = [i for i in unshuffle if i.class_index == cls]
            paired, left = self._match_class(a, b)
            matches += paired
            unmatched += left
        return MatchResult(tuple(matches), tuple(unmatched))

    def _match_class(
        self, a: list[Instance], b: list[Instance]
    ) -> tuple[list[Match], list[Unmatched]]:
        """Hungarian assignment of one class's instances, gated by ``max_cost``."""
        if not a or not b:
            return [], [Unmatched(i, "walkthrough", "absent") for i in a] + [
                Unmatched(i, "unshuffle", "absent") for i in b
            ]
        cost = np.asarray(self.cost(a, b), dtype=np.float64)
        if cost.shape != (len(a), len(b)) or not np.isfinite(cost).all():
            raise ValueError(
                f"the appearance cost must return a finite ({len(a)}, {len(b)}) matrix,"
                f" got shape {cost.shape}"
            )
        allowed = cost <= self.max_cost if self.max_cost is not None else np.ones(cost.shape, bool)
        distance = _distances(a, b)
        pairs = []
        if self.in_place_first and CLASS_KIND[a[0].class_name] == "pickupable":
            # Pairs that stayed put, then the Hungarian on the rest.
            pairs = gated_assignment(distance, allowed & _overlapping(a, b))
        rows = [r for r in range(len(a)) if r not in {r for r, _ in pairs}]
        cols = [c for c in range(len(b)) if c not in {c for _, c in pairs}]
        rest = np.ix_(rows, cols)
        more = gated_assignment(cost[rest] + self.position_weight * distance[rest], allowed[rest])
        pairs = sorted(pairs + [(rows[r], cols[c]) for r, c in more])
        matches = [Match(a[r], b[c], float(cost[r, c])) for r, c in pairs]
        left = [
            Unmatched(a[r], "walkthrough", "outnumbered" if allowed[r].any() else "appearance")
            for r in sorted(set(range(len(a))) - {r for r, _ in pairs})
        ]
        left += [
            Unmatched(b[c], "unshuffle", "outnumbered" if allowed[:, c].any() else "appearance")
            for c in sorted(set(range(len(b))) - {c for _, c in pairs})
        ]
        return matches, left


def _overlapping(a: Sequence[Instance], b: Sequence[Instance]) -> np.ndarray:
    """``(len(a), len(b))`` bool: the bounding boxes share volume (touching is not enough)."""
    lower_a, upper_a = (np.array([getattr(i, k) for i in a])[:, None] for k in ("lower", "upper"))
    lower_b, upper_b = (np.array([getattr(i, k) for i in b])[None] for k in ("lower", "upper"))
    return ((lower_a < upper_b) & (lower_b < upper_a)).all(-1)


def _distances(a: Sequence[Instance], b: Sequence[Instance]) -> np.ndarray:
    """``(len(a), len(b))`` centroid distances, metres."""
    return np.linalg.norm(
        np.array([i.centroid for i in a])[:, None] - np.array([i.centroid for i in b])[None],
        axis=-1,
    )
