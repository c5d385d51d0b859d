"""Precision and recall of predicted disagreements against the ground truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mass_rl.rearrange import (
    DisagreementScorer,
    GroundTruthChange,
    GroundTruthOpenable,
    MapDisagreementDetector,
    MapInstances,
)

MUG = GroundTruthChange("mug", (0.0, 0.0, 0.9), (2.0, 1.0, 0.9))
BOOK = GroundTruthChange("book", (1.0, 1.0, 0.5), (-1.0, 2.0, 0.0))
FRIDGE = GroundTruthOpenable("fridge_0", "fridge", (3.0, 0.0, 0.0))


def moved(name: str, at) -> tuple:
    return ("moved", name, at)


def summary(score: dict) -> tuple:
    return score["precision"], score["recall"], score["true_positives"], score["false_positives"]


class TestHandCases:
    def test_perfect(self):
        predicted = [moved("mug", (2.1, 1.0, 0.9)), moved("book", (-1.0, 2.0, 0.1))]
        predicted.append(("openness", "fridge", (3.2, 0.3, 0.9)))  # a centroid half-way up
        score = DisagreementScorer().score(predicted, [MUG, BOOK], [FRIDGE])
        assert summary(score) == (1.0, 1.0, 3, 0) and score["false_negatives"] == 0
        assert score["per_class"]["fridge"]["recall"] == 1.0

    def test_one_false_positive(self):
        predicted = [moved("mug", (2.0, 1.0, 0.9)), moved("book", (-1.0, 2.0, 0.0))]
        predicted.append(moved("cup", (0.0, 0.0, 0.0)))
        score = DisagreementScorer().score(predicted, [MUG, BOOK])
        assert summary(score) == (pytest.approx(2 / 3), 1.0, 2, 1)
        cup = score["per_class"]["cup"]
        assert (cup["precision"], cup["recall"], cup["false_positives"]) == (0.0, None, 1)

    def test_one_missed(self):
        score = DisagreementScorer().score([moved("mug", (2.0, 1.0, 0.9))], [MUG, BOOK], [FRIDGE])
        assert summary(score) == (1.0, pytest.approx(1 / 3), 1, 0)
        assert score["false_negatives"] == 2
        assert score["per_class"]["book"] == {
            "precision": None,
            "recall": 0.0,
            "true_positives": 0,
            "false_positives": 0,
            "false_negatives": 1,
        }

    def test_nothing_predicted_nothing_changed(self):
        score = DisagreementScorer().score([], [])
        assert summary(score) == (None, None, 0, 0) and score["per_class"] == {}


class TestTruePositiveRule:
    def test_the_class_must_match(self):
        score = DisagreementScorer().score([moved("cup", (2.0, 1.0, 0.9))], [MUG])
        assert score["true_positives"] == 0

    def test_the_distance_is_to_the_current_position(self):
        at_goal = DisagreementScorer().score([moved("mug", MUG.goal_position)], [MUG])
        assert at_goal["true_positives"] == 0
        scorer = DisagreementScorer(max_distance=0.3)
        assert scorer.score([moved("mug", (2.25, 1.0, 0.9))], [MUG])["true_positives"] == 1
        assert scorer.score([moved("mug", (2.35, 1.0, 0.9))], [MUG])["true_positives"] == 0

    def test_openables_are_judged_in_the_floor_plane(self):
        scorer = DisagreementScorer(openable_max_distance=0.5)
        high = scorer.score([("openness", "fridge", (3.3, 0.3, 1.8))], [], [FRIDGE])
        assert high["true_positives"] == 1  # 1.8 m up, 0.42 m away on the floor
        far = scorer.score([("openness", "fridge", (3.4, 0.4, 0.0))], [], [FRIDGE])
        assert far["true_positives"] == 0

    def test_a_kind_only_matches_its_own_ground_truth(self):
        score = DisagreementScorer().score([moved("fridge", (3.0, 0.0, 0.0))], [], [FRIDGE])
        assert summary(score)[2:] == (0, 1)

    def test_one_to_one(self):
        """Two predictions at one mug: one true positive, one false positive."""
        twice = [moved("mug", (2.0, 1.0, 0.9)), moved("mug", (2.1, 1.0, 0.9))]
        assert summary(DisagreementScorer().score(twice, [MUG])) == (0.5, 1.0, 1, 1)

    def test_pairs_maximise_true_positives(self):
        """Greedy nearest-first pairing would give the first prediction MUG and stop at one."""
        other = GroundTruthChange("mug", (0, 0, 0), (2.4, 1.0, 0.9))
        predicted = [moved("mug", (2.15, 1.0, 0.9)), moved("mug", (1.75, 1.0, 0.9))]
        score = DisagreementScorer(max_distance=0.3).score(predicted, [MUG, other])
        assert score["true_positives"] == 2


def test_scores_a_detection_and_is_json(grid, instance, box):
    mug_then = instance("mug", box((0, 0, 3), (3, 3, 5)))
    mug_now = instance("mug", box((40, 20, 3), (43, 23, 5)))
    floor = box((-5, -5, 2), (50, 30, 3))  # both maps see it, so each sees the other's place empty
    maps = [
        MapInstances.from_voxels(grid, [i], np.vstack([i.voxels, floor]))
        for i in (mug_then, mug_now)
    ]
    detection = MapDisagreementDetector().compare(*maps)
    truth = GroundTruthChange(
        "mug", tuple(mug_then.centroid), tuple(np.asarray(mug_now.centroid) + 0.02)
    )
    score = DisagreementScorer()(detection.disagreements, [truth])
    assert json.loads(json.dumps(score)) == score
    assert summary(score) == (1.0, 1.0, 1, 0)


class TestValidation:
    @pytest.mark.parametrize("options", [{"max_distance": 0}, {"openable_max_distance": np.inf}])
    def test_distances(self, options):
        with pytest.raises(ValueError, match=next(iter(options))):
            DisagreementScorer(**options)

    @pytest.mark.parametrize(
        "prediction", [("teleported", "mug", (0, 0, 0)), moved("unicorn", (0, 0, 0))]
    )
    def test_predictions(self, prediction):
        with pytest.raises(ValueError, match="a prediction must be"):
            DisagreementScorer().score([prediction], [])

    def test_ground_truth_records(self):
        with pytest.raises(ValueError, match="object_type"):
            GroundTruthChange("unicorn", (0, 0, 0), (0, 0, 0))
        with pytest.raises(ValueError, match="current_position must be 3 finite numbers"):
            GroundTruthChange("mug", (0, 0, 0), (0, 0))
        with pytest.raises(ValueError, match="position must be 3 finite numbers"):
            GroundTruthOpenable("fridge_0", "fridge", (0, float("nan"), 0))
        assert GroundTruthChange("mug", np.zeros(3), (1, 2, 3)).current_position == (1.0, 2.0, 3.0)
