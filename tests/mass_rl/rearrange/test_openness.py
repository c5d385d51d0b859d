"""The openness rule: a changed openness is flagged, an unchanged openable never is.

The scenes are hand-made voxel sets: a cabinet 12 x 10 x 17 voxels on a floor
layer (k = 2), its front at j = 109 facing +j. The floor is seen all around
it, in the border columns too (a floor sliver shares a column with each
side face), but never under it.
"""

from __future__ import annotations

import numpy as np
import pytest

from mass_rl.rearrange import MapInstances, Match, OpennessRule, contradicted_voxels

LOW, HIGH = (100, 100, 3), (112, 110, 20)  # the cabinet's box [LOW, HIGH)


@pytest.fixture
def cabinet(box):
    """Faces of the cabinet by name, plus an open door and a pulled-out drawer."""
    (i0, j0, k0), (i1, j1, k1) = LOW, HIGH
    return {
        "front": box((i0, j1 - 1, k0), (i1, j1, k1)),
        "top": box((i0, j0, k1 - 1), (i1, j1, k1)),
        "left": box((i0, j0, k0), (i0 + 1, j1, k1)),
        "right": box((i1 - 1, j0, k0), (i1, j1, k1)),
        # Hinged at the front left edge, swung 90 degrees: it stands along +j.
        "door": box((i0, j1, k0 + 1), (i0 + 1, j1 + 11, k1 - 1)),
        # A drawer pulled out by 3 voxels: its front and its top.
        "drawer": np.vstack(
            [
                box((i0 + 1, j1 + 2, 14), (i1 - 1, j1 + 3, 18)),
                box((i0 + 1, j1, 17), (i1 - 1, j1 + 2, 18)),
            ]
        ),
    }


@pytest.fixture
def floor(box):
    """The floor layer around the cabinet (its border columns included), not under it."""
    layer = box((80, 80, 2), (140, 140, 3))
    (i0, j0, _), (i1, j1, _) = LOW, HIGH
    inner = (
        (layer[:, 0] > i0) & (layer[:, 0] < i1 - 1) & (layer[:, 1] >= j0) & (layer[:, 1] < j1 - 1)
    )
    return layer[~inner]


@pytest.fixture
def scene(grid, instance, cabinet, floor):
    """A map seeing the named cabinet parts (and the floor unless told otherwise)."""

    def make(*parts: str, with_floor: bool = True):
        voxels = np.unique(np.vstack([cabinet[p] for p in parts]), axis=0)
        found = instance("cabinet", voxels)
        seen = np.vstack([voxels, floor]) if with_floor else voxels
        return found, MapInstances.from_voxels(grid, [found], seen)

    return make


def judge(rule, walkthrough, unshuffle):
    (a, map_a), (b, map_b) = walkthrough, unshuffle
    return rule(Match(a, b, 0.0), map_a, map_b)


class TestChanged:
    @pytest.mark.parametrize("part, count", [("door", 150), ("drawer", 50)])
    def test_opened_in_the_unshuffle(self, scene, part, count):
        evidence = judge(OpennessRule(), scene("front", "top"), scene("front", "top", part))
        assert evidence.judged and evidence.changed
        assert (evidence.walkthrough_changed, evidence.unshuffle_changed) == (0, count)

    def test_open_in_the_walkthrough_closed_in_the_unshuffle(self, scene):
        evidence = judge(OpennessRule(), scene("front", "top", "door"), scene("front", "top"))
        assert evidence.changed and evidence.walkthrough_changed == 150

    def test_the_contradicted_voxels_are_the_swung_door(self, scene, cabinet):
        (_, closed_map), (opened, _) = scene("front", "top"), scene("front", "top", "door")
        found = contradicted_voxels(opened, closed_map)
        door = cabinet["door"]
        # Next to the front (one voxel: the tolerance) and above the hinge column: not counted.
        expected = door[door[:, 1] >= HIGH[1] + 1]
        assert {tuple(v) for v in found.tolist()} == {tuple(v) for v in expected.tolist()}

    def test_a_lid_opened_above_its_body(self, grid, instance, box, floor):
        """A hamper: its closed lid is a thin layer seen from above; opened, it stands up."""
        front, top = box((100, 110, 3), (108, 111, 11)), box((100, 100, 11), (108, 111, 12))
        body = np.vstack([front, top])
        lid = box((100, 101, 12), (108, 102, 20))  # upright near the back edge
        closed, opened = (
            instance("laundry_hamper", body),
            instance("laundry_hamper", np.vstack([body, lid])),
        )
        maps = [
            MapInstances.from_voxels(grid, [i], np.vstack([i.voxels, floor]))
            for i in (closed, opened)
        ]
        evidence = OpennessRule()(Match(closed, opened, 0.0), *maps)
        assert (
            evidence.changed
            and evidence.unshuffle_changed > 0
            and evidence.walkthrough_changed == 0
        )

    def test_thresholds(self, scene):
        walkthrough, unshuffle = scene("front", "top"), scene("front", "top", "door")
        assert not judge(OpennessRule(min_changed_voxels=151), walkthrough, unshuffle).changed
        assert not judge(OpennessRule(min_changed_fraction=0.5), walkthrough, unshuffle).changed


class TestNeverFlaggedUnchanged:
    def test_the_same_cabinet(self, scene):
        evidence = judge(OpennessRule(), scene("front", "top"), scene("front", "top"))
        assert evidence.judged and not evidence.changed
        assert (evidence.walkthrough_changed, evidence.unshuffle_changed) == (0, 0)

    def test_seen_from_other_sides(self, scene):
        """Walkthrough: front, top and left side; unshuffle: front and right side only."""
        evidence = judge(OpennessRule(), scene("front", "top", "left"), scene("front", "right"))
        assert evidence.judged and not evidence.changed
        assert (evidence.walkthrough_changed, evidence.unshuffle_changed) == (0, 0)

    def test_one_voxel_of_jitter(self, grid, instance, cabinet, floor):
        front = cabinet["front"]
        a, b = instance("cabinet", front), instance("cabinet", front + (0, 1, 0))
        maps = [MapInstances.from_voxels(grid, [i], np.vstack([i.voxels, floor])) for i in (a, b)]
        evidence = OpennessRule()(Match(a, b, 0.0), *maps)
        assert not evidence.changed and evidence.unshuffle_changed == 0

    def test_an_open_door_seen_only_up_to_mid_height(self, grid, instance, cabinet, floor):
        """From a crouch one map saw only the lower half of the open door, and the floor."""
        full = np.vstack([cabinet["front"], cabinet["door"]])
        lower = full[full[:, 2] < 10]
        a, b = instance("cabinet", full), instance("cabinet", lower)
        maps = [MapInstances.from_voxels(grid, [i], np.vstack([i.voxels, floor])) for i in (a, b)]
        evidence = OpennessRule()(Match(a, b, 0.0), *maps)
        assert not evidence.changed and evidence.walkthrough_changed == 0

    def test_not_where_the_other_map_did_not_look(self, scene):
        """The walkthrough never saw the floor in front: the open door contradicts nothing."""
        walkthrough = scene("front", "top", with_floor=False)
        evidence = judge(OpennessRule(), walkthrough, scene("front", "top", "door"))
        assert evidence.judged and not evidence.changed and evidence.unshuffle_changed == 0

    def test_too_little_seen_is_not_judged(self, scene):
        evidence = judge(
            OpennessRule(min_voxels=1000), scene("front", "top"), scene("front", "top", "door")
        )
        assert not evidence.judged and not evidence.changed


@pytest.mark.parametrize(
    "options",
    [
        {"min_voxels": 0},
        {"tolerance": -1},
        {"min_changed_voxels": 0},
        {"min_changed_fraction": 1.5},
    ],
)
def test_validation(options):
    with pytest.raises(ValueError, match=next(iter(options))):
        OpennessRule(**options)
