"""RearrangementPolicy: conflict-free order, checked pickups with retries, checked drops."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from envs import CLASS_INDEX
from mass_rl.mapping import VoxelGrid
from mass_rl.navigation import LatticePlanner, PathFollower, Traversability
from mass_rl.rearrange import (
    Disagreement,
    Match,
    RearrangementPolicy,
    conflict_free_order,
    instances_from_voxels,
)

GRID = VoxelGrid()


def _instance(point, cls="mug"):
    index = GRID.world_to_index(torch.tensor([point], dtype=torch.float32)).numpy()
    pair = np.concatenate([index, index + [0, 0, 1]])  # two voxels: the smallest instance
    return instances_from_voxels(pair, CLASS_INDEX[cls], grid=GRID, colors=[(0.5,) * 3] * 2)[0]


def _moved(current, goal, cls="mug") -> Disagreement:
    match = Match(_instance(goal, cls), _instance(current, cls), 0.0)
    return Disagreement("moved", match, float(np.linalg.norm(np.subtract(current, goal))))


def _step(pose, action):
    """The benchmark's kinematics in the agent's frame (every move succeeds)."""
    x, y, z, yaw, pitch = pose
    turns = {"move_ahead": 0, "move_left": 1, "move_back": 2, "move_right": 3}
    if action in turns:
        heading = yaw + turns[action] * math.pi / 2
        return [x + 0.25 * math.cos(heading), y + 0.25 * math.sin(heading), z, yaw, pitch]
    yaw += {"rotate_left": math.pi / 2, "rotate_right": -math.pi / 2}.get(action, 0.0)
    pitch += {"look_down": math.radians(30), "look_up": -math.radians(30)}.get(action, 0.0)
    z = {"crouch": 0.9, "stand": 1.5}.get(action, z)
    return [x, y, z, yaw, pitch]


def _run(
    disagreements,
    *,
    pickup_works_at: int,
    drop_works_at: int = 1,
    drop_works_near=None,
    instances=(),
    max_attempts=2,
    poses=None,
    fallen_below_view=False,
):
    """Drive the policy; pickups (drops) succeed from the ``pickup_works_at``-th
    (``drop_works_at``-th) try, 1-based, drops only within 1.5 m of
    ``drop_works_near`` if given, and with ``fallen_below_view`` a dropped
    object is picked up only looking 60 degrees down. ``poses`` collects the
    pose of every action."""
    policy = RearrangementPolicy(
        PathFollower(LatticePlanner(Traversability())), max_attempts=max_attempts
    )
    obs = {"pose": [0.0, 0.0, 1.5, 0.0, 0.0], "action_success": True, "held": -1}
    policy.observe(obs)
    actions, pickups, drops, fallen = [], 0, 0, False
    plan = policy.run(disagreements, instances=instances)
    action = next(plan, None)
    while action is not None:
        actions.append(action)
        if poses is not None:
            poses.append(obs["pose"])
        success, held = True, obs["held"]
        if action.startswith("pickup_"):
            pickups += 1
            success = pickups >= pickup_works_at
            if fallen and fallen_below_view:
                success &= obs["pose"][4] > math.radians(59)
            held = CLASS_INDEX[action.removeprefix("pickup_")] if success else -1
            fallen &= not success
        elif action == "drop_held_object_with_snap":
            drops += 1
            success, held = drops >= drop_works_at, -1
            if drop_works_near is not None:
                success &= math.dist(obs["pose"][:3], drop_works_near) <= 1.5
            fallen = not success
        obs = {"pose": _step(obs["pose"], action), "action_success": success, "held": held}
        try:
            action = plan.send(obs)
        except StopIteration:
            action = None
        assert len(actions) < 200, "the policy must finish"
    return policy, actions


def test_a_moved_object_is_picked_carried_and_dropped():
    policy, actions = _run([_moved((1.0, 0.0, 0.8), (-1.0, 0.5, 0.8))], pickup_works_at=1)
    assert actions.count("pickup_mug") == 1 and actions[-1] == "drop_held_object_with_snap"
    assert [o.status for o in policy.outcomes] == ["placed"] and policy.outcomes[0].attempts == 1


def test_a_failed_pickup_is_retried_from_another_viewpoint_then_given_up():
    policy, actions = _run([_moved((1.0, 0.0, 0.8), (-1.0, 0.5, 0.8))], pickup_works_at=2)
    assert actions.count("pickup_mug") == 2 and policy.outcomes[0].status == "placed"
    first, second = [i for i, a in enumerate(actions) if a == "pickup_mug"]
    assert any(a.startswith("move_") for a in actions[first:second]), "it walks elsewhere"
    policy, actions = _run([_moved((1.0, 0.0, 0.8), (-1.0, 0.5, 0.8))], pickup_works_at=9)
    assert actions.count("pickup_mug") == 2 and "drop_held_object_with_snap" not in actions
    assert policy.outcomes[0].status == "pickup_failed"


def test_a_failed_drop_is_picked_up_and_retried_elsewhere_then_reported():
    moved = _moved((1.0, 0.0, 0.8), (-1.0, 0.5, 0.8))
    policy, actions = _run([moved], pickup_works_at=1, drop_works_at=2)
    assert actions.count("drop_held_object_with_snap") == 2 and actions.count("pickup_mug") == 2
    assert policy.outcomes[0].status == "placed"
    first = actions.index("drop_held_object_with_snap")
    assert actions[first + 1] == "pickup_mug", "it picks the fallen object up at once"
    poses = []
    policy, actions = _run([moved], pickup_works_at=1, drop_works_at=9, poses=poses)
    drops = [poses[i] for i, a in enumerate(actions) if a == "drop_held_object_with_snap"]
    assert len(drops) == 3 and policy.outcomes[0].status == "drop_failed"
    assert math.dist(drops[-1][:2], (1.0, 0.0)) <= 1.2, "last, where it was found"
    assert actions[-1] == "drop_held_object_with_snap", "hands stay free after the last try"


def test_an_object_that_was_in_place_all_along_is_put_back():
    """A false disagreement: the object snaps only where it was found, its own goal."""
    moved = _moved((2.0, 0.0, 0.8), (-1.5, 0.5, 0.8))
    policy, actions = _run([moved], pickup_works_at=1, drop_works_near=(2.0, 0.0, 0.8))
    assert policy.outcomes[0].status == "returned"
    assert actions.count("drop_held_object_with_snap") == 3, "two tries at the goal first"


def test_a_fallen_object_out_of_view_is_picked_up_looking_down():
    moved = _moved((1.0, 0.0, 0.8), (-1.0, 0.5, 1.6))  # a high goal: the view aims up
    policy, actions = _run([moved], pickup_works_at=1, drop_works_at=2, fallen_below_view=True)
    assert policy.outcomes[0].status == "placed"
    first = actions.index("drop_held_object_with_snap")
    looks = actions[first:].index("drop_held_object_with_snap", 1)
    assert "look_down" in actions[first : first + looks], "it looked down for the fallen object"


def test_a_failed_drop_tries_the_goal_of_a_look_alike_next():
    """Two mugs matched crosswise: the one picked for ``first`` belongs at ``second``'s goal."""
    first = _moved((1.0, 0.0, 0.8), (-2.0, 0.5, 0.8))
    second = _moved((0.0, 2.0, 0.8), (2.5, 2.5, 0.8))
    poses = []
    policy, actions = _run(
        [first, second], pickup_works_at=1, drop_works_near=(2.5, 2.5, 0.8), poses=poses
    )
    assert [o.status for o in policy.outcomes] == ["placed", "placed"]
    drops = [poses[i] for i, a in enumerate(actions) if a == "drop_held_object_with_snap"]
    assert math.dist(drops[0][:2], (-2.0, 0.5)) <= 1.2, "its own goal first"
    assert math.dist(drops[1][:2], (2.5, 2.5)) <= 1.2, "then the look-alike's"


def test_a_pickup_is_made_nearer_the_object_than_any_other_of_its_class():
    moved = _moved((1.0, 0.0, 0.8), (-1.0, 0.5, 0.8))
    rival = _instance((0.5, -0.25, 0.8))  # another mug, between the start and this one

    def pickup_eye(instances):
        poses = []
        _, actions = _run([moved], pickup_works_at=1, instances=instances, poses=poses)
        return np.array(poses[actions.index("pickup_mug")][:3])

    def nearer_the_object(eye):
        return np.linalg.norm(moved.current - eye) < np.linalg.norm(rival.centroid - eye)

    assert not nearer_the_object(pickup_eye(())), "the nearest viewpoint favours the rival"
    assert nearer_the_object(pickup_eye([moved.match.unshuffle, rival]))


def test_an_object_whose_goal_is_occupied_waits_for_the_occupant():
    blocker = _moved(current=(2.0, 0.0, 0.8), goal=(3.0, 0.0, 0.8), cls="cup")
    waiting = _moved(current=(0.0, 2.0, 0.8), goal=(2.05, 0.0, 0.8))
    assert conflict_free_order([waiting, blocker]) == [blocker, waiting]
    swap_a = _moved(current=(1.0, 0.0, 0.8), goal=(0.0, 1.0, 0.8))
    swap_b = _moved(current=(0.0, 1.0, 0.8), goal=(1.0, 0.0, 0.8), cls="cup")
    assert conflict_free_order([swap_a, swap_b]) == [swap_a, swap_b], "a cycle keeps its order"


def test_bad_attempts():
    with pytest.raises(ValueError, match="max_attempts"):
        RearrangementPolicy(PathFollower(LatticePlanner(Traversability())), max_attempts=0)
