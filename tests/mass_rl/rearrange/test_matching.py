"""Matching: per class, Hungarian on appearance; unmatched instances come back with a reason."""

from __future__ import annotations

import numpy as np
import pytest

from mass_rl.rearrange import ColorDistance, InstanceMatcher, gated_assignment

RED, BLUE, NAVY = (0.9, 0.1, 0.1), (0.1, 0.1, 0.9), (0.1, 0.1, 0.7)


@pytest.fixture
def mug(instance, box):
    """A 2 x 2 x 2 mug with its lower corner at voxel ``(i, 0, 3)``."""

    def make(i: int, color, name: str = "mug"):
        return instance(name, box((i, 0, 3), (i + 2, 2, 5)), color)

    return make


def pairs(result):
    return [(m.walkthrough, m.unshuffle) for m in result.matches]


class TestPairing:
    def test_colours_decide_the_pairing(self, mug):
        red, blue = mug(0, RED), mug(10, BLUE)
        red_now, blue_now = mug(40, RED), mug(50, BLUE)
        result = InstanceMatcher()([red, blue], [blue_now, red_now])
        assert pairs(result) == [(red, red_now), (blue, blue_now)]
        assert result.unmatched == ()

    def test_a_swap(self, mug):
        """Two mugs traded places: each still matches itself, by colour, across the swap."""
        red, blue = mug(0, RED), mug(10, BLUE)
        red_now, blue_now = mug(10, RED), mug(0, BLUE)
        result = InstanceMatcher()([red, blue], [red_now, blue_now])
        assert pairs(result) == [(red, red_now), (blue, blue_now)]
        assert [m.distance for m in result.matches] == pytest.approx([0.5, 0.5])

    def test_the_position_prior_settles_near_ties(self, mug):
        """Two red mugs, 0.04 apart in colour (view noise): each pairs with the one nearby."""
        a, b = mug(0, RED), mug(40, (0.86, 0.1, 0.1))
        near_b, near_a = mug(41, RED), mug(1, (0.86, 0.1, 0.1))
        assert pairs(InstanceMatcher()([a, b], [near_b, near_a])) == [(a, near_a), (b, near_b)]
        # On appearance alone the colour noise decides, and swaps them across the room.
        alone = InstanceMatcher(position_weight=0.0, in_place_first=False)
        assert pairs(alone([a, b], [near_b, near_a])) == [(a, near_b), (b, near_a)]

    def test_an_object_seen_in_place_in_both_maps_pairs_with_itself_first(self, mug):
        """One bottle stayed, its look-alike moved 3 m; the colours favour the cross pairing."""
        stayed, moved = mug(0, RED), mug(20, (0.75, 0.1, 0.1))
        stayed_now, moved_now = mug(1, (0.75, 0.1, 0.1)), mug(80, RED)
        crosswise = [(stayed, moved_now), (moved, stayed_now)]
        assert (
            pairs(InstanceMatcher(in_place_first=False)([stayed, moved], [stayed_now, moved_now]))
            == crosswise
        )
        result = InstanceMatcher()([stayed, moved], [stayed_now, moved_now])
        assert pairs(result) == [(stayed, stayed_now), (moved, moved_now)]

    def test_the_prior_is_too_weak_to_keep_a_moved_object_from_itself(self, mug):
        red, blue = mug(0, RED), mug(10, BLUE)
        red_now = mug(100, RED)  # 5 m away, next to where the blue one was
        result = InstanceMatcher(max_cost=None)([red, blue], [red_now])
        assert pairs(result) == [(red, red_now)]

    def test_classes_are_matched_separately(self, mug):
        mug_then, cup_now = mug(0, RED), mug(0, RED, "cup")
        result = InstanceMatcher()([mug_then], [cup_now])
        assert result.matches == ()
        assert [(u.phase, u.reason) for u in result.unmatched] == [
            ("walkthrough", "absent"),
            ("unshuffle", "absent"),
        ]

    def test_the_cost_is_pluggable(self, instance, box):
        """A cost on size pairs the big mug with the big one, whatever the colours say."""

        def size_difference(a, b):
            return np.abs(np.subtract.outer([i.num_voxels for i in a], [i.num_voxels for i in b]))

        big, small = (
            instance("mug", box((0, 0, 3), (3, 3, 6)), RED),
            instance("mug", box((9, 0, 3), (10, 1, 5)), BLUE),
        )
        big_now, small_now = (
            instance("mug", box((20, 0, 3), (23, 3, 6)), BLUE),
            instance("mug", box((30, 0, 3), (31, 1, 5)), RED),
        )
        by_size = InstanceMatcher(cost=size_difference, max_cost=None)(
            [big, small], [small_now, big_now]
        )
        assert pairs(by_size) == [(big, big_now), (small, small_now)]
        by_colour = InstanceMatcher(max_cost=None)([big, small], [small_now, big_now])
        assert pairs(by_colour) == [(big, small_now), (small, big_now)]

    def test_a_bad_cost_is_reported(self, mug):
        matcher = InstanceMatcher(cost=lambda a, b: np.zeros((1, 1)))
        with pytest.raises(ValueError, match=r"finite \(2, 1\) matrix"):
            matcher([mug(0, RED), mug(5, RED)], [mug(10, RED)])


class TestUnmatched:
    def test_leftovers_and_their_reasons(self, mug):
        red, blue, navy = mug(0, RED), mug(10, BLUE), mug(20, NAVY)
        blue_now = mug(40, (0.1, 0.1, 0.85))
        result = InstanceMatcher()([red, blue, navy], [blue_now])
        assert pairs(result) == [(blue, blue_now)]
        reasons = {id(u.instance): (u.phase, u.reason) for u in result.unmatched}
        assert reasons == {
            id(red): ("walkthrough", "appearance"),  # nothing in the unshuffle looks like it
            id(navy): ("walkthrough", "outnumbered"),  # it could match, but blue fits better
        }

    def test_the_gate_keeps_different_objects_apart(self, mug):
        red, blue_now = mug(0, RED), mug(40, BLUE)
        gated = InstanceMatcher()([red], [blue_now])
        assert gated.matches == ()
        assert {(u.phase, u.reason) for u in gated.unmatched} == {
            ("walkthrough", "appearance"),
            ("unshuffle", "appearance"),
        }
        ungated = InstanceMatcher(max_cost=None)([red], [blue_now])
        assert pairs(ungated) == [(red, blue_now)] and ungated.unmatched == ()

    def test_the_gate_prefers_more_pairs(self, mug):
        """Red-ish matches the closer of two, unless that leaves the other unmatched."""
        a, b = mug(0, (0.5, 0.1, 0.1)), mug(10, (0.8, 0.1, 0.1))
        a_now, b_now = mug(20, (0.6, 0.1, 0.1)), mug(30, (0.3, 0.1, 0.1))
        # Alone, a fits a_now best (0.1), but b reaches only a_now (0.2 < 0.3 <= 0.5).
        result = InstanceMatcher(max_cost=0.3)([a, b], [a_now, b_now])
        assert pairs(result) == [(a, b_now), (b, a_now)]

    @pytest.mark.parametrize(
        "options",
        [
            {"max_cost": -0.1},
            {"max_cost": float("nan")},
            {"max_cost": float("inf")},
            {"position_weight": -1.0},
        ],
    )
    def test_validation(self, options):
        with pytest.raises(ValueError, match=next(iter(options))):
            InstanceMatcher(**options)


def test_color_distance(mug):
    cost = ColorDistance()([mug(0, (0, 0, 0))], [mug(5, (1, 1, 1)), mug(10, (0, 0.6, 0.8))])
    np.testing.assert_allclose(cost, [[np.sqrt(3), 1.0]])


def test_gated_assignment():
    cost = np.array([[1.0, 2.0], [3.0, 4.0], [0.5, 9.0]])
    assert gated_assignment(cost, np.ones_like(cost, bool)) == [(0, 1), (2, 0)]
    assert gated_assignment(cost, cost < 2) == [(2, 0)]
    assert gated_assignment(np.zeros((0, 2)), np.zeros((0, 2), bool)) == []
