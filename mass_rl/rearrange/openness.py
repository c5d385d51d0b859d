"""Did an openable's openness change between the maps? Judged from its voxels.

An opened door, drawer or lid moves part of the openable's voxels: one map's
instance holds voxels that the other map *contradicts*
(:func:`~mass_rl.rearrange.evidence.contradicted_voxels`: the other map has
no voxel of the class near them, and saw surfaces below them all around, so
it looked through their place). That only counts where the other map looked:
parts of an unchanged openable that one map did not see are not
contradicted, so an unchanged openable is not flagged (the official MaSS
code toggles every matched openable blindly).

The openness is judged only when each map holds at least ``min_voxels`` of
the openable, and flagged changed when one instance has at least
``min_changed_voxels`` contradicted voxels making up at least
``min_changed_fraction`` of it.
"""

from __future__ import annotations

from dataclasses import dataclass

from mass_rl.rearrange.evidence import contradicted_voxels
from mass_rl.rearrange.instances import MapInstances
from mass_rl.rearrange.matching import Match

__all__ = ["OpennessEvidence", "OpennessRule"]


@dataclass(frozen=True)
class OpennessEvidence:
    """What the openness rule found for one matched openable.

    Args:
        judged: both maps held enough of the openable to judge it.
        changed: the openness is taken to have changed.
        walkthrough_changed: walkthrough voxels contradicted by the unshuffle map.
        unshuffle_changed: unshuffle voxels contradicted by the walkthrough map.
        changed_fraction: the larger of the two counts' fractions of their instance.
    """

    judged: bool
    changed: bool
    walkthrough_changed: int
    unshuffle_changed: int
    changed_fraction: float


class OpennessRule:
    """Decides from two maps' voxels whether an openable's openness changed.

    See the module docstring for the rule.

    Args:
        min_voxels: keyword-only; each map must hold this many voxels of the
            openable for it to be judged (default 30: half of a microwave
            front, 10 x 6 voxels at 5 cm).
        tolerance: keyword-only; voxels within this Chebyshev distance of
            the other map's voxels of the class are explained (default 1).
        min_changed_voxels: keyword-only; contradicted voxels needed (default 10).
        min_changed_fraction: keyword-only; and the fraction of the instance
            they must make up (default 0.05).

    Raises:
        ValueError: for an option out of range.

    Examples:
        A cabinet's front (10 x 10 voxels at j = 100) above a floor seen in
        both maps; in the unshuffle its door stands open along +j at i = 110.

        >>> from envs import CLASS_INDEX
        >>> from mass_rl.mapping import VoxelGrid
        >>> from mass_rl.rearrange import instances_from_voxels
        >>> grid, cabinet = VoxelGrid(), CLASS_INDEX["cabinet"]
        >>> floor = [[i, j, 2] for i in range(90, 130) for j in range(90, 130)]
        >>> front = [[i, 100, k] for i in range(100, 110) for k in range(3, 13)]
        >>> door = [[110, j, k] for j in range(100, 110) for k in range(3, 13)]
        >>> closed = instances_from_voxels(front, cabinet, grid=grid)[0]
        >>> opened = instances_from_voxels(front + door, cabinet, grid=grid)[0]
        >>> walkthrough = MapInstances.from_voxels(grid, [closed], floor + front)
        >>> unshuffle = MapInstances.from_voxels(grid, [opened], floor + front + door)
        >>> rule = OpennessRule()
        >>> evidence = rule(Match(closed, opened, 0.0), walkthrough, unshuffle)
        >>> evidence.changed, evidence.unshuffle_changed
        (True, 80)
        >>> rule(Match(closed, closed, 0.0), walkthrough, walkthrough).changed
        False
    """

    def __init__(
        self,
        *,
        min_voxels: int = 30,
        tolerance: int = 1,
        min_changed_voxels: int = 10,
        min_changed_fraction: float = 0.05,
    ):
        for name, value, low in (
            ("min_voxels", min_voxels, 1),
            ("tolerance", tolerance, 0),
            ("min_changed_voxels", min_changed_voxels, 1),
        ):
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name} must be an int >= {low}, got {value!r}")
        if not 0.0 <= float(min_changed_fraction) <= 1.0:
            raise ValueError(
                f"min_changed_fraction must be in [0, 1], got {min_changed_fraction!r}"
            )
        self.min_voxels = min_voxels
        self.tolerance = tolerance
        self.min_changed_voxels = min_changed_voxels
        self.min_changed_fraction = float(min_changed_fraction)

    def __call__(
        self, match: Match, walkthrough: MapInstances, unshuffle: MapInstances
    ) -> OpennessEvidence:
        """Judge one matched openable.

        Args:
            match: the openable's match.
            walkthrough: the walkthrough map's instances and observed voxels.
            unshuffle: the unshuffle map's instances and observed voxels.

        Returns:
            The :class:`OpennessEvidence`.
        """
        a, b = match.walkthrough, match.unshuffle
        if min(a.num_voxels, b.num_voxels) < self.min_voxels:
            return OpennessEvidence(False, False, 0, 0, 0.0)
        in_a = len(contradicted_voxels(a, unshuffle, tolerance=self.tolerance))
        in_b = len(contradicted_voxels(b, walkthrough, tolerance=self.tolerance))
        fraction = max(in_a / a.num_voxels, in_b / b.num_voxels)
        changed = any(
            n >= self.min_changed_voxels and n / i.num_voxels >= self.min_changed_fraction
            for n, i in ((in_a, a), (in_b, b))
        )
        return OpennessEvidence(True, changed, in_a, in_b, fraction)
