"""The detector: moved pickupables (the 0.05 m rule) and openables whose openness changed.

Scenes are hand-made: mugs of 3 x 3 x 2 voxels stand on a floor layer (k = 2)
that each map sees everywhere but under its own objects.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from envs import CLASS_INDEX
from mass_rl.mapping import SemanticVoxelMap, VoxelGrid
from mass_rl.rearrange import MapDisagreementDetector, MapInstances

RED, BLUE = (0.9, 0.1, 0.1), (0.1, 0.1, 0.9)


@pytest.fixture
def mug(instance, box):
    """A mug with its lower corner at voxel ``(i, j, 3)``."""

    def make(i: int, j: int = 10, color=RED):
        return instance("mug", box((i, j, 3), (i + 3, j + 3, 5)), color)

    return make


@pytest.fixture
def room(grid, box):
    """A map of ``instances`` on a floor it sees around them (unless ``floor_seen=False``)."""
    floor = box((0, 0, 2), (80, 30, 3))

    def make(*instances, floor_seen: bool = True):
        voxels = np.vstack([i.voxels for i in instances]) if instances else np.zeros((0, 3))
        under = {tuple(v) for v in voxels[:, :2].tolist()}
        visible = [f for f in floor if tuple(f[:2]) not in under] if floor_seen else []
        return MapInstances.from_voxels(grid, instances, np.vstack([voxels, *visible]))

    return make


def found(detection):
    return [(d.kind, d.class_name) for d in detection.disagreements]


class TestMoved:
    def test_a_moved_object_is_flagged_and_an_unmoved_one_not(self, mug, room):
        moved, stays = mug(0), mug(50, color=BLUE)
        moved_now = mug(20)
        detection = MapDisagreementDetector().compare(
            room(moved, stays), room(moved_now, mug(50, color=BLUE))
        )
        assert found(detection) == [("moved", "mug")]
        (d,) = detection.disagreements
        np.testing.assert_allclose(d.current, moved_now.centroid)  # where it is now
        np.testing.assert_allclose(d.goal, moved.centroid)  # where it belongs
        assert d.score == pytest.approx(1.0)  # 20 voxels
        assert len(detection.matches) == 2 and detection.unmatched == ()
        assert json.loads(json.dumps(d.to_dict()))["goal"] == pytest.approx(moved.centroid)

    def test_the_005_m_rule(self, instance, box, mug, room):
        detector = MapDisagreementDetector(ignore_overlapping=False, move_evidence=0.0)
        wider = instance("mug", box((0, 10, 3), (4, 13, 5)), RED)  # its centroid is 0.025 m off
        assert detector.compare(room(mug(0)), room(wider)).disagreements == ()
        (d,) = detector.compare(room(mug(0)), room(mug(2))).disagreements
        assert d.score == pytest.approx(0.1)

    def test_the_threshold_is_an_option(self, mug, room):
        detector = MapDisagreementDetector(move_threshold=0.5)
        assert detector.compare(room(mug(0)), room(mug(9))).disagreements == ()
        assert len(detector.compare(room(mug(0)), room(mug(11))).disagreements) == 1

    def test_overlapping_boxes_are_not_a_move(self, mug, room):
        """A centroid shifted by 2 voxels with overlapping boxes: another view of the same mug."""
        assert MapDisagreementDetector().compare(room(mug(0)), room(mug(2))).disagreements == ()
        # Touching boxes do not overlap.
        assert len(MapDisagreementDetector().compare(room(mug(0)), room(mug(3))).disagreements) == 1

    def test_a_move_needs_a_map_to_see_a_place_empty(self, mug, room):
        """Neither map saw the floor: a mug here, a mug there, maybe two mugs."""
        walkthrough, unshuffle = room(mug(0), floor_seen=False), room(mug(20), floor_seen=False)
        assert MapDisagreementDetector().compare(walkthrough, unshuffle).disagreements == ()
        paper = MapDisagreementDetector(move_evidence=0.0)  # the paper's rule: distance only
        assert found(paper.compare(walkthrough, unshuffle)) == [("moved", "mug")]
        # One map seeing the other's place empty is enough.
        assert len(MapDisagreementDetector().compare(room(mug(0)), unshuffle).disagreements) == 1

    def test_a_swap(self, mug, room):
        """Two mugs trade places: matched across the swap, but each place still holds a mug.

        So no map saw a place without a mug, and the evidence rule keeps quiet
        (the benchmark never puts an object where another one belongs).
        """
        red, blue = mug(0), mug(10, color=BLUE)
        walkthrough, unshuffle = room(red, blue), room(mug(10), mug(0, color=BLUE))
        assert MapDisagreementDetector().compare(walkthrough, unshuffle).disagreements == ()
        detection = MapDisagreementDetector(move_evidence=0.0).compare(walkthrough, unshuffle)
        assert found(detection) == [("moved", "mug"), ("moved", "mug")]
        goals = sorted(d.goal[0] for d in detection.disagreements)
        assert goals == pytest.approx(sorted([red.centroid[0], blue.centroid[0]]))

    def test_unmatched_instances_are_reported_not_flagged(self, mug, room):
        """Seen in the walkthrough, hidden in the unshuffle: no place to take it from."""
        detection = MapDisagreementDetector().compare(
            room(mug(0), mug(20, color=BLUE)), room(mug(40))
        )
        assert found(detection) == [("moved", "mug")]
        (left,) = detection.unmatched
        assert (left.phase, left.reason) == ("walkthrough", "appearance")
        np.testing.assert_allclose(left.instance.color, BLUE)


class TestOpenness:
    @pytest.fixture
    def cabinet(self, instance, box, grid):
        """A map of a cabinet front over a floor; ``opened`` adds a swung door."""
        floor = box((80, 80, 2), (140, 140, 3))
        front = box((100, 100, 3), (112, 101, 20))
        door = box((100, 101, 4), (101, 112, 19))

        def make(opened: bool):
            voxels = np.vstack([front, door]) if opened else front
            found = instance("cabinet", voxels, (0.6, 0.4, 0.2))
            return MapInstances.from_voxels(grid, [found], np.vstack([voxels, floor]))

        return make

    def test_a_changed_openness_is_flagged(self, cabinet):
        detection = MapDisagreementDetector().compare(cabinet(False), cabinet(True))
        assert found(detection) == [("openness", "cabinet")]
        (d,) = detection.disagreements
        assert d.openness.changed and d.score == d.openness.changed_fraction > 0
        np.testing.assert_allclose(d.current, detection.unshuffle.instances[0].centroid)

    def test_an_unchanged_openable_is_never_flagged(self, cabinet):
        assert MapDisagreementDetector().compare(cabinet(True), cabinet(True)).disagreements == ()
        assert MapDisagreementDetector().compare(cabinet(False), cabinet(False)).disagreements == ()

    def test_an_openable_is_never_moved(self, instance, box, room):
        """Its centroid shifts (each map saw another end of it), but openables do not move."""
        left = instance("cabinet", box((0, 0, 3), (20, 2, 10)))
        right = instance("cabinet", box((10, 0, 3), (30, 2, 10)))
        detection = MapDisagreementDetector(ignore_overlapping=False, move_evidence=0.0).compare(
            room(left, floor_seen=False), room(right, floor_seen=False)
        )
        assert detection.disagreements == () and len(detection.matches) == 1


class TestOnMaps:
    @staticmethod
    def room(row: int, grid: VoxelGrid | None = None) -> SemanticVoxelMap:
        """A camera 1 m above the floor looks down at a mug on image row ``row``."""
        depth, labels = torch.ones(8, 8), torch.zeros(8, 8, dtype=torch.int64)
        depth[row : row + 2, 3:5], labels[row : row + 2, 3:5] = 0.9, CLASS_INDEX["mug"]
        k = torch.tensor([[20.0, 0, 3.5], [0, 20, 3.5], [0, 0, 1]])
        vmap = SemanticVoxelMap(grid=grid)
        vmap.update(depth, k, torch.tensor([0, 0, 1, 0, math.pi / 2]), class_index=labels)
        return vmap

    def test_maps_in_detection_out(self):
        detection = MapDisagreementDetector()(self.room(1), self.room(5))
        assert found(detection) == [("moved", "mug")]
        (d,) = detection.disagreements
        np.testing.assert_allclose(d.goal, [0.1, 0.0, 0.1], atol=1e-6)
        np.testing.assert_allclose(d.current, [-0.1, 0.0, 0.1], atol=1e-6)

    def test_empty_maps(self):
        detection = MapDisagreementDetector()(SemanticVoxelMap(), SemanticVoxelMap())
        assert detection.disagreements == detection.matches == detection.unmatched == ()

    def test_the_maps_must_share_a_grid(self):
        other = VoxelGrid.from_bounds((-4, -4, -0.125), (4, 4, 3.075))
        with pytest.raises(ValueError, match="share a grid"):
            MapDisagreementDetector()(self.room(1), self.room(1, other))


@pytest.mark.parametrize(
    "options, match",
    [
        ({"move_threshold": -0.01}, "move_threshold"),
        ({"move_threshold": float("nan")}, "move_threshold"),
        ({"move_evidence": 1.5}, "move_evidence"),
    ],
)
def test_validation(options, match):
    with pytest.raises(ValueError, match=match):
        MapDisagreementDetector(**options)
