"""Unit tests for envs.metrics on hand-built poses with hand-computed values."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from envs.metrics import (
    METRIC_NAMES,
    PoseComparison,
    changed_seen_metrics,
    compare_poses,
    iou_box_3d,
    misplaced_names,
    object_energy,
    poses_equal,
    rearrangement_metrics,
    rotation_distance_deg,
    total_energy,
    walkthrough_metrics,
)
from envs.poses import ObjectPose, obb_corners

IDENTITY = (0.0, 0.0, 0.0, 1.0)
HALF = (0.5, 0.5, 0.5)  # unit cube
N = 13  # RoomR's grid points per axis


def yaw(deg: float) -> tuple[float, float, float, float]:
    return tuple(Rotation.from_euler("z", deg, degrees=True).as_quat())


def box(
    name: str = "b",
    position=(0.0, 0.0, 0.0),
    rotation=IDENTITY,
    half_extents=HALF,
    *,
    object_type: str = "box",
    openness: float | None = None,
    pickupable: bool = True,
    broken: bool = False,
) -> ObjectPose:
    return ObjectPose(
        name,
        object_type,
        tuple(float(v) for v in position),
        tuple(float(v) for v in rotation),
        half_extents,
        openness,
        pickupable,
        broken,
    )


def cabinet(name: str = "cab", openness: float = 0.0, *, broken: bool = False) -> ObjectPose:
    return ObjectPose(
        name, "cabinet", (1.0, 2.0, 0.5), IDENTITY, None, openness, False, broken=broken
    )


def corners(pose: ObjectPose) -> np.ndarray:
    c = obb_corners(pose)
    assert c is not None
    return c


def iou_for_overlap(k_inside: int) -> float:
    """IoU of two unit cubes when k of the 13 grid layers of b fall inside a."""
    inter = k_inside / N
    return inter / (2.0 - inter)


class TestIouBox3d:
    def test_identical_boxes(self):
        c = corners(box(rotation=yaw(17), half_extents=(0.1, 0.2, 0.3)))
        assert iou_box_3d(c, c) == pytest.approx(1.0, abs=1e-12)

    def test_disjoint_boxes(self):
        a = corners(box())
        b = corners(box(position=(1.8, 0.0, 0.0)))
        assert iou_box_3d(a, b) == 0.0
        assert iou_box_3d(b, a) == 0.0

    def test_half_overlap_along_x(self):
        a = corners(box())
        b = corners(box(position=(0.5, 0.0, 0.0)))
        iou = iou_box_3d(a, b)
        # True IoU is 1/3; with 13 layers the estimate is off by at most one layer.
        assert iou_for_overlap(6) <= iou <= iou_for_overlap(7)
        assert abs(iou - 1.0 / 3.0) < 0.04
        # Exactly: the layer at the boundary counts (tolerance 1e-3) -> 7/13 inside.
        assert iou == pytest.approx(7.0 / 19.0, abs=1e-12)
        assert iou_box_3d(b, a) == pytest.approx(7.0 / 19.0, abs=1e-12)

    def test_cube_yawed_90_equals_itself(self):
        a = corners(box())
        b = corners(box(rotation=yaw(90)))
        assert not np.allclose(a, b)  # corner order differs
        assert iou_box_3d(a, b) == pytest.approx(1.0, abs=1e-12)

    def test_cube_yawed_45(self):
        # Square vs itself rotated 45 deg: intersection is an octagon of area 2*sqrt(2) - 2.
        inter = 2.0 * math.sqrt(2.0) - 2.0
        expected = inter / (2.0 - inter)  # = 1/sqrt(2)
        iou = iou_box_3d(corners(box()), corners(box(rotation=yaw(45))))
        # The 13-layer estimate is ~0.75 here; a wrong frame would give 1 or far less.
        assert iou == pytest.approx(expected, abs=0.06)

    def test_small_box_inside_big_box(self):
        big = corners(box(half_extents=(1.0, 0.5, 0.5)))  # volume 2
        small = corners(box(position=(0.25, 0.0, 0.0)))  # volume 1, inside big
        # Every point of the small box is inside the big one: I = 1, IoU = 1 / (2 + 1 - 1).
        assert iou_box_3d(big, small) == 0.5

    def test_wrong_shape_raises(self):
        good = corners(box())
        with pytest.raises(ValueError, match=r"\(8, 3\)"):
            iou_box_3d(good[:4], good)
        with pytest.raises(ValueError, match=r"\(8, 3\)"):
            iou_box_3d(good, good.T)

    def test_degenerate_box_gives_zero(self):
        good = corners(box())
        flat = corners(box(half_extents=(0.5, 0.5, 0.0)))
        assert iou_box_3d(good, flat) == 0.0
        assert iou_box_3d(np.zeros((8, 3)), good) == 0.0

    def test_non_rectangular_corners_give_zero(self):
        sheared = corners(box()).copy()
        sheared[4] += (0.0, 0.7, 0.0)  # x edge no longer orthogonal to y edge
        assert iou_box_3d(sheared, corners(box())) == 0.0


class TestRotationDistance:
    def test_identity_is_zero(self):
        assert rotation_distance_deg(yaw(33), yaw(33)) == pytest.approx(0.0, abs=1e-9)

    def test_yaw_90_is_45(self):
        # Half the L1 rotation-vector angle: 90 deg -> 45.
        assert rotation_distance_deg(IDENTITY, yaw(90)) == pytest.approx(45.0)

    def test_relative_rotation_about_x(self):
        rx = lambda d: tuple(Rotation.from_euler("x", d, degrees=True).as_quat())  # noqa: E731
        assert rotation_distance_deg(rx(90), rx(30)) == pytest.approx(30.0)

    def test_sums_absolute_components(self):
        # Rotation vector (a, -a, 0): L1 = 2a, distance = a in degrees (rad->deg / 2 * 2a).
        a = math.radians(40)
        q = tuple(Rotation.from_rotvec([a, -a, 0.0]).as_quat())
        assert rotation_distance_deg(q, IDENTITY) == pytest.approx(40.0)

    def test_unnormalised_and_sign_flipped_quaternions(self):
        q = np.array(yaw(60))
        assert rotation_distance_deg(3.0 * q, -q) == pytest.approx(0.0, abs=1e-9)


class TestComparePoses:
    def test_small_move_shortcut_gives_exact_one(self):
        goal = box("m")
        cur = box("m", position=(0.009, 0.0, 0.0), rotation=yaw(19))  # rot dist 9.5
        assert iou_box_3d(corners(goal), corners(cur)) < 0.95  # sampling would not give 1
        c = compare_poses(goal, cur)
        assert c.iou == 1.0
        assert c.position_distance == pytest.approx(0.009)
        assert c.broken is False

    def test_no_shortcut_when_moved_or_turned_too_much(self):
        goal = box("m")
        moved = compare_poses(goal, box("m", position=(0.011, 0.0, 0.0), rotation=yaw(5)))
        turned = compare_poses(goal, box("m", position=(0.009, 0.0, 0.0), rotation=yaw(21)))
        assert moved.iou is not None and moved.iou < 1.0
        assert turned.iou is not None and turned.iou < 0.95

    def test_static_openable_has_no_iou(self):
        c = compare_poses(cabinet(openness=0.1), cabinet(openness=0.6))
        assert c == PoseComparison(
            iou=None, openness_diff=pytest.approx(0.5), position_distance=None, broken=False
        )

    def test_broken_current_is_all_none(self):
        c = compare_poses(box("m"), box("m", broken=True))
        assert c == PoseComparison(
            iou=None, openness_diff=None, position_distance=None, broken=True
        )

    def test_inconsistent_poses_raise(self):
        with pytest.raises(ValueError, match="types"):
            compare_poses(box("m"), box("m", object_type="mug"))
        with pytest.raises(ValueError, match="box"):
            compare_poses(box("m"), box("m", half_extents=None))
        with pytest.raises(ValueError, match="openness"):
            compare_poses(box("m", openness=0.3), box("m"))


class TestPosesEqual:
    def test_openness_exactly_threshold_is_equal(self):
        assert poses_equal(cabinet(openness=0.0), cabinet(openness=0.2))

    def test_openness_above_threshold_is_unequal(self):
        assert not poses_equal(cabinet(openness=0.0), cabinet(openness=0.21))

    def test_iou_exactly_half_is_unequal(self):
        goal = box("m", half_extents=(1.0, 0.5, 0.5))
        cur = box("m", position=(0.25, 0.0, 0.0))
        assert compare_poses(goal, cur).iou == 0.5
        assert not poses_equal(goal, cur)

    def test_iou_above_half_is_equal(self):
        goal = box("m")
        cur = box("m", position=(0.2, 0.0, 0.0))  # IoU ~ 0.8/1.2
        assert poses_equal(goal, cur)

    def test_broken_is_unequal(self):
        assert not poses_equal(box("m"), box("m", broken=True))
        assert not poses_equal(cabinet(), cabinet(broken=True))

    def test_pickupable_openable_checks_openness(self):
        goal = box("laptop", object_type="laptop", openness=0.0)
        assert not poses_equal(goal, replace(goal, openness=0.8))


class TestObjectEnergy:
    def test_in_place_is_zero(self):
        goal = box("m", rotation=yaw(30))
        assert object_energy(goal, goal) == 0.0
        assert object_energy(goal, replace(goal, position=(0.001, 0.0, 0.0))) == 0.0

    def test_disjoint_uses_corner_distance(self):
        goal = box("m")
        cur = box("m", position=(1.8, 0.0, 0.0))
        # Nearest corners: x = 0.5 vs x = 1.3 -> d_min = 0.8; E = 0.5 * 1 + 0.5 * 0.8 / 2.
        assert object_energy(goal, cur) == pytest.approx(0.7)

    def test_disjoint_diagonal_corner_distance(self):
        goal = box("m")
        cur = box("m", position=(1.5, 1.4, 0.0))
        d_min = math.hypot(0.5, 0.4)  # gaps of 0.5 along x and 0.4 along y
        assert object_energy(goal, cur) == pytest.approx(0.5 + 0.5 * d_min / 2.0)

    def test_far_away_saturates_at_one(self):
        assert object_energy(box("m"), box("m", position=(0.0, 5.0, 0.0))) == 1.0

    def test_partial_overlap_has_no_position_term(self):
        goal = box("m")
        cur = box("m", position=(0.5, 0.0, 0.0))
        iou = 7.0 / 19.0
        assert object_energy(goal, cur) == pytest.approx(0.5 * (1.0 - iou / 0.5))

    def test_zero_at_iou_half_quirk(self):
        goal = box("m", half_extents=(1.0, 0.5, 0.5))
        cur = box("m", position=(0.25, 0.0, 0.0))  # IoU exactly 0.5, see TestPosesEqual
        assert object_energy(goal, cur) == 0.0
        assert not poses_equal(goal, cur)

    def test_broken_is_one(self):
        assert object_energy(box("m"), box("m", broken=True)) == 1.0
        assert object_energy(cabinet(), cabinet(broken=True)) == 1.0

    def test_broken_goal_treated_as_unbroken(self):
        goal = box("m", broken=True)
        assert object_energy(goal, replace(goal, broken=False)) == 0.0

    def test_static_openable_is_step_in_openness(self):
        assert object_energy(cabinet(openness=0.0), cabinet(openness=0.2)) == 0.0
        assert object_energy(cabinet(openness=0.0), cabinet(openness=0.21)) == 1.0

    def test_pickupable_openable_ignores_openness(self):
        goal = box("laptop", object_type="laptop", openness=0.0)
        opened = replace(goal, openness=0.8)
        assert object_energy(goal, opened) == 0.0
        moved_and_opened = replace(opened, position=(1.8, 0.0, 0.0))
        assert object_energy(goal, moved_and_opened) == pytest.approx(0.7)


def mug(position=(0.0, 0.0, 0.05), **kw) -> ObjectPose:
    return box("mug_1", position, half_extents=(0.05, 0.05, 0.05), object_type="mug", **kw)


def book(position=(2.0, 0.0, 0.1), **kw) -> ObjectPose:
    return box("book_1", position, half_extents=(0.1, 0.15, 0.02), object_type="book", **kw)


def bowl(position=(-1.0, 1.0, 0.05), **kw) -> ObjectPose:
    return box("bowl_1", position, half_extents=(0.08, 0.08, 0.04), object_type="bowl", **kw)


GOAL = [mug(), book(), bowl(), cabinet(openness=0.0)]
KEYS = {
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
}
# Start: mug moved 3 m away (energy 1), cabinet opened (energy 1); book and bowl in place.
START = [mug(position=(3.0, 0.0, 0.05)), book(), bowl(), cabinet(openness=0.7)]
# Mug put back 0.3 m short: nearest corners 0.2 m apart -> energy 0.5 + 0.5 * 0.1 = 0.55.
MUG_NEAR = mug(position=(0.3, 0.0, 0.05))


class TestRearrangementMetrics:
    def test_everything_fixed(self):
        end = list(reversed(GOAL))  # matched by name, not order
        m = rearrangement_metrics(GOAL, START, end)
        assert set(m) == KEYS
        assert all(type(v) is float for v in m.values())
        assert m["success"] == 1.0
        assert m["prop_fixed"] == 1.0
        assert m["prop_fixed_strict"] == 1.0
        assert m["num_initially_misplaced"] == 2.0
        assert m["num_fixed"] == 2.0
        assert m["num_misplaced"] == 0.0
        assert m["num_newly_misplaced"] == 0.0
        assert m["start_energy"] == 2.0
        assert m["end_energy"] == 0.0
        assert m["energy_prop"] == 0.0
        assert m["prop_misplaced"] == 0.0
        assert m["change_energy"] == 2.0
        assert m["num_changed"] == 2.0
        assert m["num_broken"] == 0.0

    def test_one_fixed_one_not(self):
        end = [MUG_NEAR, book(), bowl(), cabinet(openness=0.0)]
        m = rearrangement_metrics(GOAL, START, end)
        assert m["success"] == 0.0
        assert m["num_fixed"] == 1.0
        assert m["prop_fixed"] == 0.5
        assert m["prop_fixed_strict"] == 0.5
        assert m["num_misplaced"] == 1.0
        assert m["prop_misplaced"] == 0.5
        assert m["end_energy"] == pytest.approx(0.55)
        assert m["energy_prop"] == pytest.approx(0.55 / 2.0)
        # Mug moved from 3.0 to 0.3 (disjoint; corner gap 2.6 -> 1), cabinet closed (1).
        assert m["change_energy"] == 2.0
        assert m["num_changed"] == 2.0

    def test_newly_misplaced_zeroes_strict(self):
        end = [mug(), book(position=(2.0, 1.0, 0.1)), bowl(), cabinet(openness=0.0)]
        m = rearrangement_metrics(GOAL, START, end)
        assert m["prop_fixed"] == 1.0
        assert m["prop_fixed_strict"] == 0.0
        assert m["num_newly_misplaced"] == 1.0
        assert m["num_misplaced"] == 1.0
        assert m["success"] == 0.0
        assert m["num_changed"] == 3.0

    def test_nothing_initially_misplaced(self):
        m = rearrangement_metrics(GOAL, GOAL, GOAL)
        assert m["num_initially_misplaced"] == 0.0
        assert m["prop_fixed"] == 1.0
        assert m["prop_fixed_strict"] == 1.0
        assert m["prop_misplaced"] == 0.0
        assert m["energy_prop"] == 0.0
        assert m["success"] == 1.0

    def test_nothing_initially_misplaced_but_something_moved(self):
        end = [mug(), book(), bowl(), cabinet(openness=0.5)]
        m = rearrangement_metrics(GOAL, GOAL, end)
        assert m["prop_fixed"] == 1.0
        assert m["prop_fixed_strict"] == 0.0
        # Documented convention: denominators of 0 are taken as 1.
        assert m["prop_misplaced"] == 1.0
        assert m["energy_prop"] == 1.0
        assert m["start_energy"] == 0.0

    def test_broken_object(self):
        end = [mug(broken=True), book(), bowl(), cabinet(openness=0.0)]
        m = rearrangement_metrics(GOAL, START, end)
        assert m["num_broken"] == 1.0
        assert m["end_energy"] == 1.0
        assert m["num_fixed"] == 1.0
        assert m["prop_fixed_strict"] == 0.5

    def test_mismatched_names_raise(self):
        extra = [*START, box("vase_1", object_type="vase")]
        with pytest.raises(ValueError, match=r"start.*extra \['vase_1'\]"):
            rearrangement_metrics(GOAL, extra, GOAL)
        with pytest.raises(ValueError, match=r"end.*missing \['bowl_1'\]"):
            rearrangement_metrics(GOAL, START, GOAL[:2] + GOAL[3:])

    def test_duplicate_names_raise(self):
        with pytest.raises(ValueError, match="mug_1"):
            rearrangement_metrics(GOAL, START, [*GOAL, mug()])


class TestStepHelpers:
    def test_total_energy(self):
        assert total_energy(GOAL, START) == 2.0
        assert total_energy(GOAL, [MUG_NEAR, *GOAL[1:]]) == pytest.approx(0.55)
        assert total_energy(GOAL, GOAL[::-1]) == 0.0

    def test_misplaced_names_in_goal_order(self):
        assert misplaced_names(GOAL, START[::-1]) == ["mug_1", "cab"]
        assert misplaced_names(GOAL, GOAL) == []

    def test_misplaced_names_uses_equality_not_energy(self):
        goal = [box("m", half_extents=(1.0, 0.5, 0.5))]
        cur = [box("m", position=(0.25, 0.0, 0.0))]  # IoU exactly 0.5
        assert total_energy(goal, cur) == 0.0
        assert misplaced_names(goal, cur) == ["m"]

    def test_mismatched_names_raise(self):
        with pytest.raises(ValueError, match="missing"):
            total_energy(GOAL, GOAL[1:])
        with pytest.raises(ValueError, match="extra"):
            misplaced_names(GOAL, [*GOAL, box("x")])


class TestWalkthroughMetrics:
    def test_values(self):
        m = walkthrough_metrics(
            seen=["a", "b", "chair"],
            scored={"a", "b", "c", "d"},
            visited_cells=30,
            reachable_cells=120,
        )
        assert m == {"prop_obj_seen": 0.5, "prop_visited": 0.25}

    def test_all_seen_and_visited(self):
        m = walkthrough_metrics(seen={"a"}, scored={"a"}, visited_cells=7, reachable_cells=7)
        assert m == {"prop_obj_seen": 1.0, "prop_visited": 1.0}

    @pytest.mark.parametrize(
        ("visited", "reachable", "message"),
        [
            (1, 0, "reachable_cells"),
            (0, -3, "reachable_cells"),
            (11, 10, "exceeds"),
            (-1, 5, ">= 0"),
        ],
    )
    def test_invalid_cells_raise(self, visited, reachable, message):
        with pytest.raises(ValueError, match=message):
            walkthrough_metrics(
                seen=set(), scored={"a"}, visited_cells=visited, reachable_cells=reachable
            )


def test_metric_names_are_every_reported_metric_once():
    a = box("a")
    reported = [
        *rearrangement_metrics([a], [a], [a]),
        *walkthrough_metrics(seen=set(), scored={"a"}, visited_cells=1, reachable_cells=1),
        *changed_seen_metrics([set(), set()], changed={"a"}),
    ]
    assert sorted(METRIC_NAMES) == sorted(reported)


def test_changed_seen_metrics_count_each_phase_apart():
    m = changed_seen_metrics([{"mug", "bed"}, {"book", "mug"}], changed=("mug", "book", "door"))
    assert m == {
        "prop_changed_seen_walkthrough": 1 / 3,
        "prop_changed_seen_unshuffle": 2 / 3,
    }
    assert changed_seen_metrics([set(), set()], changed=())["prop_changed_seen_unshuffle"] == 1.0
    assert len(set(METRIC_NAMES)) == len(METRIC_NAMES)
