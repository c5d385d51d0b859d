"""Precision and recall of predicted disagreements against the ground truth.

The ground truth comes as plain records, so this module needs no simulator:
:class:`GroundTruthChange` for each moved pickupable and
:class:`GroundTruthOpenable` for each openable whose openness changed, with
positions in the maps' frame (relative to the episode start).

A ``"moved"`` prediction is a true positive when its class is the object's
and its current position (the unshuffle centroid) lies within
``max_distance`` (default 0.5 m, 3D) of the object's current position. An
``"openness"`` prediction is one when its class is the openable's and its
position lies within ``openable_max_distance`` (default 0.75 m) of the
openable's, measured in the floor plane: an openable's reference point (its
base, its centre) and the centroid of its seen surfaces differ in height
by up to half its height. Predictions and ground truth pair one-to-one: per
kind, the Hungarian algorithm maximises the number of true positives, then
minimises their total distance.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from envs.classes import CLASS_INDEX
from mass_rl.rearrange.disagreement import Disagreement
from mass_rl.rearrange.matching import gated_assignment

__all__ = ["DisagreementScorer", "GroundTruthChange", "GroundTruthOpenable"]


@dataclass(frozen=True)
class GroundTruthChange:
    """A pickupable the unshuffle moved.

    Args:
        object_type: its class name (a key of ``envs.CLASS_INDEX``).
        goal_position: ``(3,)`` where it belongs (walkthrough), metres.
        current_position: ``(3,)`` where it is at the unshuffle's start, metres.
    """

    object_type: str
    goal_position: tuple[float, float, float]
    current_position: tuple[float, float, float]

    def __post_init__(self) -> None:
        _check_class(self.object_type)
        object.__setattr__(self, "goal_position", _point("goal_position", self.goal_position))
        object.__setattr__(
            self, "current_position", _point("current_position", self.current_position)
        )


@dataclass(frozen=True)
class GroundTruthOpenable:
    """An openable whose openness the unshuffle changed.

    Args:
        name: its instance name, e.g. ``"cabinet_0"``.
        object_type: its class name.
        position: ``(3,)`` a point of its body (e.g. its base centre), metres.
    """

    name: str
    object_type: str
    position: tuple[float, float, float]

    def __post_init__(self) -> None:
        _check_class(self.object_type)
        object.__setattr__(self, "position", _point("position", self.position))


def _check_class(name: str) -> None:
    if name not in CLASS_INDEX:
        raise ValueError(f"object_type must be a class of envs.CLASSES, got {name!r}")


def _point(what: str, value: Sequence[float]) -> tuple[float, float, float]:
    """``value`` as three finite floats (numpy scalars become plain floats, for JSON)."""
    point = tuple(float(v) for v in value)
    if len(point) != 3 or not np.isfinite(point).all():
        raise ValueError(f"{what} must be 3 finite numbers (x, y, z), got {value!r}")
    return point


def _counts(tp: int, fp: int, fn: int) -> dict:
    """Counts with precision and recall; ``None`` where undefined (nothing to divide)."""
    return {
        "precision": tp / (tp + fp) if tp + fp else None,
        "recall": tp / (tp + fn) if tp + fn else None,
        "true_positives": tp,
        "false_positives": fp,
        "false_negatives": fn,
    }


class DisagreementScorer:
    """Scores an episode's predicted disagreements (see the module docstring).

    Args:
        max_distance: keyword-only; metres, 3D, for moved objects (default 0.5).
        openable_max_distance: keyword-only; metres, in the floor plane, for
            openables (default 0.75).

    Raises:
        ValueError: for a distance that is not a positive number.

    Examples:
        >>> truth = [GroundTruthChange("mug", (0.0, 0.0, 0.9), (1.0, 2.0, 0.9))]
        >>> scorer = DisagreementScorer()
        >>> score = scorer.score([("moved", "mug", (1.1, 2.0, 0.9))], truth)
        >>> score["precision"], score["recall"], score["per_class"]["mug"]["true_positives"]
        (1.0, 1.0, 1)
    """

    def __init__(self, *, max_distance: float = 0.5, openable_max_distance: float = 0.75):
        for name, value in (
            ("max_distance", max_distance),
            ("openable_max_distance", openable_max_distance),
        ):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive metres, got {value!r}")
        self.max_distance = float(max_distance)
        self.openable_max_distance = float(openable_max_distance)

    def __call__(
        self,
        predicted: Sequence[Disagreement],
        moved: Sequence[GroundTruthChange],
        opened: Sequence[GroundTruthOpenable] = (),
    ) -> dict:
        """Score detected disagreements.

        Args:
            predicted: the detector's disagreements.
            moved: the ground truth's moved pickupables.
            opened: the ground truth's changed openables.

        Returns:
            As :meth:`score`.
        """
        return self.score([(d.kind, d.class_name, d.current) for d in predicted], moved, opened)

    def score(
        self,
        predicted: Iterable[tuple[str, str, Sequence[float]]],
        moved: Sequence[GroundTruthChange],
        opened: Sequence[GroundTruthOpenable] = (),
    ) -> dict:
        """Score predictions given as plain ``(kind, class name, current position)`` triples.

        Args:
            predicted: ``("moved" | "openness", class name, (x, y, z))`` per prediction.
            moved: the ground truth's moved pickupables.
            opened: the ground truth's changed openables.

        Returns:
            A JSON-able dict: ``precision``, ``recall`` (``None`` when
            undefined: no predictions, or no ground truth), ``true_positives``,
            ``false_positives``, ``false_negatives``, and ``per_class``: the
            same five per class name that occurs in either side.

        Raises:
            ValueError: for an unknown kind or class name.
        """
        predicted = list(predicted)
        for kind, name, _ in predicted:
            if kind not in ("moved", "openness") or name not in CLASS_INDEX:
                raise ValueError(
                    f"a prediction must be ('moved' | 'openness', a class of envs.CLASSES,"
                    f" position), got kind {kind!r}, class {name!r}"
                )
        hits = self._hits(
            predicted,
            "moved",
            [t.object_type for t in moved],
            [t.current_position for t in moved],
            self.max_distance,
            dims=3,
        ) + self._hits(
            predicted,
            "openness",
            [t.object_type for t in opened],
            [t.position for t in opened],
            self.openable_max_distance,
            dims=2,
        )
        truth_classes = [t.object_type for t in (*moved, *opened)]
        return self._report([p[1] for p in predicted], truth_classes, hits)

    @staticmethod
    def _hits(
        predicted: list[tuple[str, str, Sequence[float]]],
        kind: str,
        classes: list[str],
        positions: list[Sequence[float]],
        max_distance: float,
        *,
        dims: int,
    ) -> list[str]:
        """The class of each true positive among the predictions of ``kind``.

        Pairs are one-to-one: the most pairs, then the least total distance
        over the first ``dims`` coordinates.
        """
        mine = [p for p in predicted if p[0] == kind]
        if not mine or not classes:
            return []
        guess = np.array([p[2] for p in mine], np.float64).reshape(-1, 3)[:, :dims]
        truth = np.array(positions, np.float64).reshape(-1, 3)[:, :dims]
        distance = np.linalg.norm(guess[:, None, :] - truth[None, :, :], axis=-1)
        same = np.array([p[1] for p in mine])[:, None] == np.array(classes)[None, :]
        return [
            classes[c] for _, c in gated_assignment(distance, same & (distance <= max_distance))
        ]

    @staticmethod
    def _report(predicted: list[str], truth: list[str], hits: list[str]) -> dict:
        """Overall and per-class counts from the class names of each side and of the hits."""
        per_class = {}
        for name in sorted({*predicted, *truth}):
            tp = hits.count(name)
            per_class[name] = _counts(tp, predicted.count(name) - tp, truth.count(name) - tp)
        tp = len(hits)
        return {**_counts(tp, len(predicted) - tp, len(truth) - tp), "per_class": per_class}
