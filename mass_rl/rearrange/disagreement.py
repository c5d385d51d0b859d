"""Map disagreements: what the unshuffle changed, read off the two phases' maps.

:class:`MapDisagreementDetector` runs the whole comparison (paper, Section
3, step 3): instances in both maps (:class:`InstanceExtractor`), per-class
matching (:class:`InstanceMatcher`), then a rule per matched pair:

- an openable (``envs.OPENABLE_TYPES``) whose voxels show a moved door,
  drawer or lid (:class:`OpennessRule`) -> ``"openness"``; an openable that
  looks unchanged, or that one map did not see well enough, is never flagged
  (the official code toggles every matched openable blindly);
- any other pair whose centroids are more than ``move_threshold`` apart
  -> ``"moved"``, from where it is now (the unshuffle centroid) to where it
  belongs (the walkthrough centroid). With ``ignore_overlapping`` (default)
  a pair whose bounding boxes overlap is not moved, whatever its centroid
  distance: one object seen from other sides in the two phases has its
  centroid shifted by a few centimetres (up to the 5 cm threshold in
  practice) but overlapping boxes, while the benchmark's shuffles put an
  object clear of its goal. Turn it off for envs that nudge objects by less
  than their size (RoomR counts an object misplaced below an IoU of 0.5).
  And a move needs evidence (``move_evidence``): the unshuffle map saw the
  object's old place without it, or the walkthrough map saw its new place
  without it (:func:`~mass_rl.rearrange.evidence.contradicted_voxels`). Two
  same-type objects each seen in one map only match each other, but neither
  map saw the other's place empty (it was not), so they are not a move. The
  evidence is per class, so two objects of one class that trade places show
  none either; the benchmark never moves an object to where another belongs.

Unmatched instances never become disagreements. A pickupable seen only in
the walkthrough (hidden, taken out of view, or in a place the unshuffle did
not look at) has a goal but no known current place; one seen only in the
unshuffle has no goal. Neither can be acted on as a move, so both are
returned in :attr:`Detection.unmatched` with their reason, for a policy to
search for (e.g. semantic search on the class) instead of guessing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from envs.classes import CLASS_KIND, CLASSES
from mass_rl.mapping import SemanticVoxelMap
from mass_rl.rearrange.evidence import contradicted_voxels
from mass_rl.rearrange.instances import Instance, InstanceExtractor, MapInstances
from mass_rl.rearrange.matching import InstanceMatcher, Match, Unmatched
from mass_rl.rearrange.openness import OpennessEvidence, OpennessRule

__all__ = ["Detection", "Disagreement", "DisagreementKind", "MapDisagreementDetector"]

DisagreementKind = Literal["moved", "openness"]


@dataclass(frozen=True, eq=False)
class Disagreement:
    """One thing the unshuffle changed, as the maps see it.

    Args:
        kind: ``"moved"`` or ``"openness"``.
        match: the matched pair it was read from.
        score: ``"moved"``: the centroid distance, metres; ``"openness"``:
            the contradicted fraction of the openable's voxels.
        openness: the openness rule's evidence (``"openness"`` only).
    """

    kind: DisagreementKind
    match: Match
    score: float
    openness: OpennessEvidence | None = None

    @property
    def class_index(self) -> int:
        """The object's class."""
        return self.match.unshuffle.class_index

    @property
    def class_name(self) -> str:
        """The object's class name."""
        return CLASSES[self.class_index]

    @property
    def current(self) -> np.ndarray:
        """``(3,)`` where it is now: the unshuffle instance's centroid."""
        return self.match.unshuffle.centroid

    @property
    def goal(self) -> np.ndarray:
        """``(3,)`` where it belongs: the walkthrough instance's centroid."""
        return self.match.walkthrough.centroid

    def to_dict(self) -> dict:
        """A JSON-able summary: kind, class, current and goal positions, score."""
        return {
            "kind": self.kind,
            "class": self.class_name,
            "current": self.current.tolist(),
            "goal": self.goal.tolist(),
            "score": self.score,
        }


@dataclass(frozen=True, eq=False)
class Detection:
    """Everything one comparison of two maps found.

    Args:
        disagreements: the changes, in match order (by class index).
        matches: every matched pair.
        unmatched: every instance seen in one map only, with its reason.
        walkthrough: the walkthrough map's instances.
        unshuffle: the unshuffle map's instances.
    """

    disagreements: tuple[Disagreement, ...]
    matches: tuple[Match, ...]
    unmatched: tuple[Unmatched, ...]
    walkthrough: MapInstances
    unshuffle: MapInstances


class MapDisagreementDetector:
    """Finds the disagreements between a walkthrough and an unshuffle map.

    See the module docstring for the rules.

    Args:
        extractor: keyword-only; finds the instances (default :class:`InstanceExtractor`).
        matcher: keyword-only; pairs them (default :class:`InstanceMatcher`).
        openness: keyword-only; judges openables (default :class:`OpennessRule`).
        move_threshold: keyword-only; a matched non-openable whose centroid
            moved more than this many metres is ``"moved"`` (default 0.05,
            the paper's; one voxel).
        ignore_overlapping: keyword-only; never call a pair whose bounding
            boxes overlap ``"moved"`` (default True; see the module docstring).
        move_evidence: keyword-only; a move also needs this fraction of the
            walkthrough instance contradicted by the unshuffle map, or of the
            unshuffle instance by the walkthrough map (default 0.5; 0: no
            evidence needed, the paper's rule).

    Raises:
        ValueError: for a negative or non-finite ``move_threshold``.

    Examples:
        A camera 1 m above the floor looks down at a mug; in the unshuffle
        the mug lies 0.2 m further along -x, where the walkthrough saw floor.

        >>> import math, torch
        >>> from envs import CLASS_INDEX
        >>> def room(row):  # the mug on image row ``row``
        ...     depth, labels = torch.ones(8, 8), torch.zeros(8, 8, dtype=torch.int64)
        ...     depth[row : row + 2, 3:5], labels[row : row + 2, 3:5] = 0.9, CLASS_INDEX["mug"]
        ...     k = torch.tensor([[20.0, 0, 3.5], [0, 20, 3.5], [0, 0, 1]])
        ...     vmap = SemanticVoxelMap()
        ...     vmap.update(depth, k, torch.tensor([0, 0, 1, 0, math.pi / 2]), class_index=labels)
        ...     return vmap
        >>> found = MapDisagreementDetector()(room(1), room(5))
        >>> [(d.kind, d.class_name, round(d.score, 2)) for d in found.disagreements]
        [('moved', 'mug', 0.2)]
    """

    def __init__(
        self,
        *,
        extractor: InstanceExtractor | None = None,
        matcher: InstanceMatcher | None = None,
        openness: OpennessRule | None = None,
        move_threshold: float = 0.05,
        ignore_overlapping: bool = True,
        move_evidence: float = 0.5,
    ):
        if not (np.isfinite(move_threshold) and move_threshold >= 0):
            raise ValueError(f"move_threshold must be finite metres >= 0, got {move_threshold!r}")
        if not 0.0 <= float(move_evidence) <= 1.0:
            raise ValueError(f"move_evidence must be a fraction in [0, 1], got {move_evidence!r}")
        self.extractor = InstanceExtractor() if extractor is None else extractor
        self.matcher = InstanceMatcher() if matcher is None else matcher
        self.openness = OpennessRule() if openness is None else openness
        self.move_threshold = float(move_threshold)
        self.ignore_overlapping = bool(ignore_overlapping)
        self.move_evidence = float(move_evidence)

    def __call__(self, walkthrough: SemanticVoxelMap, unshuffle: SemanticVoxelMap) -> Detection:
        """Compare two maps.

        Args:
            walkthrough: the map built in the walkthrough phase.
            unshuffle: the map built in the unshuffle phase, same grid.

        Returns:
            The :class:`Detection`.

        Raises:
            ValueError: if the maps' grids differ.
        """
        if walkthrough.grid != unshuffle.grid:
            raise ValueError(
                f"the maps must share a grid, got {walkthrough.grid} and {unshuffle.grid}"
            )
        return self.compare(self.extractor(walkthrough), self.extractor(unshuffle))

    def compare(self, walkthrough: MapInstances, unshuffle: MapInstances) -> Detection:
        """Compare two maps' instances (e.g. instances built by hand).

        Args:
            walkthrough: the walkthrough map's instances and observed voxels.
            unshuffle: the unshuffle map's, same grid.

        Returns:
            The :class:`Detection`.
        """
        result = self.matcher(walkthrough.instances, unshuffle.instances)
        found = [self._judge(m, walkthrough, unshuffle) for m in result.matches]
        return Detection(
            tuple(d for d in found if d is not None),
            result.matches,
            result.unmatched,
            walkthrough,
            unshuffle,
        )

    def _judge(
        self, match: Match, walkthrough: MapInstances, unshuffle: MapInstances
    ) -> Disagreement | None:
        """The disagreement one matched pair shows, if any."""
        if CLASS_KIND[match.unshuffle.class_name] == "openable":
            evidence = self.openness(match, walkthrough, unshuffle)
            if not evidence.changed:
                return None
            return Disagreement("openness", match, evidence.changed_fraction, evidence)
        if match.distance <= self.move_threshold:
            return None
        if self.ignore_overlapping and _boxes_overlap(match.walkthrough, match.unshuffle):
            return None
        if not self._seen_moved(match, walkthrough, unshuffle):
            return None
        return Disagreement("moved", match, match.distance)

    def _seen_moved(self, match: Match, walkthrough: MapInstances, unshuffle: MapInstances) -> bool:
        """Whether a map saw the object's place in the other map empty (``move_evidence``)."""
        if not self.move_evidence:
            return True
        return any(
            len(contradicted_voxels(i, other_map)) >= self.move_evidence * i.num_voxels
            for i, other_map in ((match.walkthrough, unshuffle), (match.unshuffle, walkthrough))
        )


def _boxes_overlap(a: Instance, b: Instance) -> bool:
    """Whether two instances' bounding boxes share volume (touching is not overlapping)."""
    return bool((a.lower < b.upper).all() and (b.lower < a.upper).all())
