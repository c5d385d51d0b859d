"""The search contract, RandomSearchPolicy and FrontierSearchPolicy on hand-drawn rooms."""

from __future__ import annotations

import numpy as np
import pytest

from mass_rl.navigation import Viewpoint
from mass_rl.search import FrontierSearchPolicy, RandomSearchPolicy

# A pocket at u 0..1, v 0..2 walled off from the rest of the room.
POCKETED = (
    "...#....",
    "...#....",
    "####....",
    "........",
    "........",
    "........",
    "........",
    "........",
)
POCKET = {(u, v) for u in range(2) for v in range(3)}

# Path-nearest frontier: (5, 0), beside the unseen (6, 0), 5 moves from (0, 0); the
# frontiers beside the unseen (0, 3) are nearer in a straight line but 10 moves round the wall.
FRONTIERS = (
    "..#?....",
    "..#.....",
    "..#.....",
    "..#.....",
    "........",
    "........",
    "?.......",
    "........",
)


def goals_of(policy, trav, pose, *, phase=0, n=1):
    return [
        policy.next_goals(vmap=None, traversability=trav, pose=pose, phase=phase) for _ in range(n)
    ]


def test_next_goals_before_reset_is_an_error(open_room, at):
    with pytest.raises(RuntimeError, match=r"reset\(seed=...\)"):
        goals_of(RandomSearchPolicy(), open_room, at((0, 0)))


def test_bad_arguments_are_refused(open_room, at):
    policy = RandomSearchPolicy()
    with pytest.raises(ValueError, match="seed must be an int >= 0"):
        policy.reset(seed=-1)
    policy.reset(seed=0)
    with pytest.raises(ValueError, match="phase must be 0"):
        goals_of(policy, open_room, at((0, 0)), phase=2)
    with pytest.raises(ValueError, match="LatticePose.from_pose"):
        goals_of(policy, open_room, [0.0, 0.0, 1.5, 0.0, 0.0])


def test_random_goals_cover_exactly_the_reachable_free_cells(room, at):
    trav = room(*POCKETED)
    policy = RandomSearchPolicy(goals_per_phase=600)
    policy.reset(seed=0)
    drawn = {goals[0] for goals in goals_of(policy, trav, at((5, 5)), n=600)}
    walls = {(u, v) for u, row in enumerate(POCKETED) for v, mark in enumerate(row) if mark == "#"}
    every_cell = {(u, v) for u in range(8) for v in range(8)}
    assert drawn == every_cell - walls - POCKET - {(5, 5)}
    assert all(trav.is_free(cell) for cell in drawn)


def test_random_goals_follow_the_seed(open_room, at):
    def draws(seed):
        policy = RandomSearchPolicy(goals_per_phase=5)
        policy.reset(seed=seed)
        return goals_of(policy, open_room, at((3, 3)), n=5)

    assert draws(1) == draws(1)
    assert draws(1) != draws(2)


def test_frontier_is_the_nearest_by_path_facing_the_unseen(room, at):
    policy = FrontierSearchPolicy()
    policy.reset(seed=0)
    trav = room(*FRONTIERS)
    assert goals_of(policy, trav, at((0, 0)))[0] == [Viewpoint((5, 0), yaw_index=0)]
    # Standing on it: the next ones, (6, 1) and (7, 0), are 2 moves away; lattice order
    # picks (6, 1), which faces (6, 0) at heading 3 (-v).
    assert goals_of(policy, trav, at((5, 0)))[0] == [Viewpoint((6, 1), yaw_index=3)]


def test_frontiers_out_of_reach_are_passed_over(room, at):
    policy = FrontierSearchPolicy()
    policy.reset(seed=0)
    trav = room(*POCKETED[:6], "??......", "........")
    [goal] = goals_of(policy, trav, at((0, 0)))[0]
    assert goal in POCKET - {(0, 0)}, "the pocket is all seen: a random cell of it, not beyond"
    # Outside, (5, 1) and (6, 2) are 4 moves away; lattice order picks (5, 1), facing (6, 1).
    assert goals_of(policy, trav, at((5, 5)))[0] == [Viewpoint((5, 1), yaw_index=0)]


def test_frontier_falls_back_to_random_once_all_is_seen(room, at):
    policy, random = FrontierSearchPolicy(goals_per_phase=3), RandomSearchPolicy(goals_per_phase=3)
    policy.reset(seed=4)
    random.reset(seed=4)
    trav = room(*POCKETED)
    fallback = goals_of(policy, trav, at((5, 5)), n=3)
    assert fallback == goals_of(random, trav, at((5, 5)), n=3)
    assert all(isinstance(goals[0], tuple) for goals in fallback)


def test_a_phase_map_is_optional_and_never_read(open_room, at):
    policy = FrontierSearchPolicy()
    policy.reset(seed=0)
    goals = policy.next_goals(
        vmap=object(), traversability=open_room, pose=at((0, 0)), phase=np.int64(1)
    )
    assert len(goals) == 1
