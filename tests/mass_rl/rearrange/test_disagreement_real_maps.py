"""On real maps: a val kitchen's walkthrough and unshuffle, seen from the same few poses.

The maps are fed straight from :class:`envs.RearrangeSim` at 64 x 64 with its
ground-truth segmentation. The poses are those from which the moved object
is interactable at its goal and at its current place, and the changed
openable is; the same poses in both phases, so the maps differ only where
the unshuffle changed the room.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from envs import RearrangeSim, TaskKey
from mass_rl.mapping import SemanticVoxelMap
from mass_rl.rearrange import (
    DisagreementScorer,
    GroundTruthChange,
    GroundTruthOpenable,
    MapDisagreementDetector,
)

KEY = TaskKey("val", "kitchen", 3, 23, 11)  # potato_2 moved, microwave_0 opened
POSES_PER_TARGET = 3


def spread(poses: list, n: int = POSES_PER_TARGET) -> list:
    return poses[:: max(1, len(poses) // n)][:n]


def viewpoints(sim: RearrangeSim) -> list:
    """Poses that see each moved object at its goal and where it is now, and each opened one."""
    world, task = sim.world, sim.task
    reachable = world.reachable(*task.start_cell)
    names = [o.name for o in world.objects]
    poses = []
    for name in task.moved:
        k = names.index(name)
        for placement in (task.start_placements[k], task.goal_placements[k]):
            world.place(k, placement)  # the walkthrough's state is restored last
            points, body = world.sample_points(k), world.body_of_object(k)
            poses += spread(world.interactable_poses(points, reachable, target=body))
    openables = [f.name for f in world.openables]
    for name in task.opened:
        k = openables.index(name)
        points, body = world.openable_points(k), world.body_of_openable(k)
        poses += spread(
            world.interactable_poses(points, reachable, target=body, distance="nearest")
        )
    return poses


def look_from(sim: RearrangeSim, pose) -> dict:
    """The frame at ``pose``: stand a quarter turn off, then ``rotate_left``."""
    sim._episode.agent = replace(pose, yaw_index=(pose.yaw_index - 1) % 4)
    obs, *_ = sim.step("rotate_left")
    return obs


def fuse(vmap: SemanticVoxelMap, obs: dict) -> None:
    semantic = obs["privileged"]["semantic"]
    vmap.update(obs["depth"], obs["intrinsics"], obs["pose"], class_index=semantic, rgb=obs["rgb"])


def ground_truth(sim: RearrangeSim, start) -> tuple[list, list]:
    """The task's changes in the maps' frame (relative to the start pose)."""
    task, world = sim.task, sim.world
    origin, c, s = start.eye()[:2], math.cos(start.yaw), math.sin(start.yaw)

    def relative(point) -> tuple:
        dx, dy = np.asarray(point[:2]) - origin
        return (c * dx + s * dy, -s * dx + c * dy, point[2])

    moved = []
    for k, spec in enumerate(world.objects):
        if spec.name in task.moved:
            goal, now = task.goal_placements[k].position, task.start_placements[k].position
            moved.append(GroundTruthChange(spec.object_type, relative(goal), relative(now)))
    opened = [
        GroundTruthOpenable(f.name, f.object_type, relative((f.x, f.y, f.z)))
        for f in world.openables
        if f.name in task.opened
    ]
    return moved, opened


@pytest.fixture(scope="module")
def episode():
    sim = RearrangeSim(width=64, height=64, privileged=True)
    try:
        sim.reset(KEY.make())
        start, poses = sim.agent, viewpoints(sim)
        truth = ground_truth(sim, start)
        maps = [SemanticVoxelMap(), SemanticVoxelMap()]
        for phase, vmap in enumerate(maps):
            if phase:
                sim.step("done")
            for pose in poses:
                fuse(vmap, look_from(sim, pose))
    finally:
        sim.close()
    return maps, truth


def test_the_moved_object_and_the_opened_openable_are_found(episode):
    maps, (moved, opened) = episode
    detection = MapDisagreementDetector()(*maps)
    found = {(d.kind, d.class_name): d for d in detection.disagreements}
    assert set(found) == {("moved", "potato"), ("openness", "microwave")}
    potato = found["moved", "potato"]
    np.testing.assert_allclose(potato.current, moved[0].current_position, atol=0.1)
    np.testing.assert_allclose(potato.goal, moved[0].goal_position, atol=0.1)
    score = DisagreementScorer()(detection.disagreements, moved, opened)
    assert (score["precision"], score["recall"]) == (1.0, 1.0)


def test_the_same_map_twice_shows_nothing(episode):
    (walkthrough, unshuffle), _ = episode
    for vmap in (walkthrough, unshuffle):
        assert MapDisagreementDetector()(vmap, vmap).disagreements == ()
