"""OracleSearchPolicy: the nearest unvisited target's viewpoints, then the next one."""

from __future__ import annotations

import pytest

from mass_rl.navigation import LatticePose, viewpoints
from mass_rl.search import OracleSearchPolicy

NEAR, FAR = (1.75, 1.75, 0.5), (0.25, 0.25, 0.5)  # seen from around cells (7, 7) and (1, 1)
OFF_MAP = (6.0, 6.0, 0.5)  # every viewpoint lies off the 8 x 8 lattice


def pose_at(view) -> LatticePose:
    """The pose a follower that reached ``view`` stands in."""
    return LatticePose(view.cell, view.yaw_index, view.pitch_index, view.standing)


def oracle(targets) -> OracleSearchPolicy:
    policy = OracleSearchPolicy(targets=targets, goals_per_phase=10)
    policy.reset(seed=0)
    return policy


def ask(policy, trav, pose, phase=0):
    return policy.next_goals(vmap=None, traversability=trav, pose=pose, phase=phase)


def test_targets_are_visited_nearest_first(open_room, at):
    policy = oracle({0: [FAR, NEAR]})
    first = ask(policy, open_room, at((7, 7)))
    assert first == viewpoints(NEAR)
    second = ask(policy, open_room, pose_at(first[0]))
    assert second == viewpoints(FAR), "NEAR was reached: move on"
    assert ask(policy, open_room, pose_at(second[-1])) == [], "all visited: nothing left"


def test_a_visit_counts_in_any_heading_but_not_in_another_posture_or_pitch(open_room, at):
    """On arrival the agent looks around (turning away) before it asks for the next goal."""
    view = ask(oracle({0: [NEAR]}), open_room, at((7, 7)))[0]
    turned = LatticePose(view.cell, (view.yaw_index + 3) % 4, view.pitch_index, view.standing)
    assert ask(oracle({0: [NEAR]}), open_room, turned) == []
    other_posture = LatticePose(view.cell, view.yaw_index, view.pitch_index, not view.standing)
    other_pitch = LatticePose(view.cell, view.yaw_index, (view.pitch_index + 2) % 4, view.standing)
    for pose in (other_posture, other_pitch):
        assert ask(oracle({0: [NEAR]}), open_room, pose) == viewpoints(NEAR)


def test_unreachable_targets_are_passed_over(room, at):
    policy = oracle({0: [OFF_MAP, NEAR]})
    assert ask(policy, room(*["." * 8] * 8), at((0, 0))) == viewpoints(NEAR)
    boxed_in = room("?#??????", "#???????", *["?" * 8] * 6)
    assert ask(oracle({0: [NEAR]}), boxed_in, at((0, 0))) == []


def test_each_phase_has_its_own_targets_and_visits(open_room, at):
    policy = oracle({0: [NEAR], 1: [FAR, NEAR]})
    reached = pose_at(ask(policy, open_room, at((7, 7)))[0])
    assert ask(policy, open_room, reached) == []
    assert ask(policy, open_room, at((7, 7)), phase=1) == viewpoints(NEAR)


def test_reset_forgets_the_visits_and_set_targets_replaces_the_targets(open_room, at):
    policy = oracle({0: [NEAR]})
    assert ask(policy, open_room, pose_at(viewpoints(NEAR)[0])) == []
    policy.reset(seed=1)
    assert ask(policy, open_room, at((0, 0))) == viewpoints(NEAR)
    policy.set_targets({1: [FAR]})
    assert ask(policy, open_room, at((0, 0))) == []
    assert ask(policy, open_room, at((0, 0)), phase=1) == viewpoints(FAR)


@pytest.mark.parametrize(
    ("targets", "match"),
    [
        ([NEAR], "targets must map each phase"),
        ({2: [NEAR]}, "phase must be 0"),
        ({0: [(1.0, 2.0)]}, r"shape \(K, 3\)"),
        ({0: [(1.0, float("nan"), 0.5)]}, "3 finite numbers"),
    ],
)
def test_bad_targets_are_refused(targets, match):
    with pytest.raises(ValueError, match=match):
        OracleSearchPolicy(targets=targets)


@pytest.mark.parametrize("reach", [0.0, -1.0, float("inf"), float("nan")])
def test_a_bad_reach_is_refused(reach):
    with pytest.raises(ValueError, match="max_distance"):
        OracleSearchPolicy(max_distance=reach)
