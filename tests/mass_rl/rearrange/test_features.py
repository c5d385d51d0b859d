"""Feature matching: the segmenter's encoder features, kept per frame, averaged per instance."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from envs import CLASS_INDEX, RearrangeSim, split_tasks
from mass_rl.mapping import VoxelGrid
from mass_rl.perception import GroundTruthSegmenter
from mass_rl.perception.learned import load_checkpoint
from mass_rl.perception.model import pixel_heights
from mass_rl.rearrange import (
    FeatureDistance,
    FeatureMemory,
    InstanceMatcher,
    SegmenterFeatures,
    instances_from_voxels,
)

CHECKPOINT = "checkpoints/segmenter.pt"
GRID = VoxelGrid()
# A 16 x 16 camera at height 1.5 m looking along +x at a wall 2 m away; the feature map has
# 2 x 2 cells of 8 x 8 pixels: the left column [1, 0], the right column [0, 1].
K = torch.tensor([[8.0, 0, 7.5], [0, 8, 7.5], [0, 0, 1]])
POSE = torch.tensor([0.0, 0.0, 1.5, 0.0, 0.0])
FEATURES = torch.tensor([[[1.0, 0.0], [1.0, 0.0]], [[0.0, 1.0], [0.0, 1.0]]])


class FixedFeatures:
    """An encoder that sees :data:`FEATURES`, its two columns swapped in a white frame."""

    channels, stride = 2, 8

    def __call__(self, rgb, depth, intrinsics, pose):
        return FEATURES.flip(2) if rgb.any() else FEATURES


def wall_frame(phase: int, *, swapped: bool = False) -> dict:
    return {
        "rgb": np.full((16, 16, 3), 255 if swapped else 0, np.uint8),
        "depth": np.full((16, 16), 2.0, np.float32),
        "intrinsics": K.numpy(),
        "pose": POSE.numpy(),
        "phase": np.array(phase),
    }


def blob(i: int, j: int):
    """A 2-voxel mug at voxel column (i, j), at the camera's height (1.525 m)."""
    voxels = [[i, j, 32], [i, j, 33]]
    return instances_from_voxels(voxels, CLASS_INDEX["mug"], grid=GRID)[0]


# Voxel i = 200 is 2.025 m ahead (on the wall); j = 160 projects to the image's left half
# (u = 7), j = 140 (1 m to the right) to its right half (u = 11); i = 230 is 3.5 m ahead,
# behind the wall.
LEFT, RIGHT, HIDDEN = blob(200, 160), blob(200, 140), blob(230, 160)


@pytest.fixture
def memory():
    memory = FeatureMemory(encoder=FixedFeatures())
    memory.clear()
    memory.add(wall_frame(0))
    memory.add(wall_frame(1))
    return memory


def test_an_instance_takes_the_features_where_its_voxels_are_the_surface_seen(memory):
    features, seen = memory.instance_features(0, [LEFT, RIGHT, HIDDEN], GRID)
    assert seen.tolist() == [True, True, False]
    torch.testing.assert_close(features[:2], torch.tensor([[1.0, 0.0], [0.0, 1.0]]))
    assert features[2].abs().sum() == 0  # behind the wall: no frame saw it
    assert memory.frames(0) == memory.frames(1) == 1
    assert memory.instance_features(0, [], GRID)[0].shape == (0, 2)


def test_feature_distance_is_cosine_and_one_for_an_unseen_instance(memory):
    cost = FeatureDistance(memory)([LEFT, RIGHT, HIDDEN], [LEFT, RIGHT])
    np.testing.assert_allclose(cost, [[0.0, 1.0], [1.0, 0.0], [1.0, 1.0]], atol=1e-6)


def test_the_matcher_pairs_on_features_where_colour_and_place_cannot_tell():
    # The two mugs swapped places: the same colour (none), and the position prior says
    # each stayed put, but the unshuffle's features are the walkthrough's, swapped.
    memory = FeatureMemory(encoder=FixedFeatures())
    memory.add(wall_frame(0))
    memory.add(wall_frame(1, swapped=True))
    left_now, right_now = blob(200, 160), blob(200, 140)
    result = InstanceMatcher(cost=FeatureDistance(memory), in_place_first=False)(
        [LEFT, RIGHT], [left_now, right_now]
    )
    pairs = {(m.walkthrough, m.unshuffle) for m in result.matches}
    assert pairs == {(LEFT, right_now), (RIGHT, left_now)}
    colour = InstanceMatcher(in_place_first=False)([LEFT, RIGHT], [left_now, right_now])
    assert {(m.walkthrough, m.unshuffle) for m in colour.matches} == {
        (LEFT, left_now),
        (RIGHT, right_now),
    }


def test_bad_depth_tolerance_is_refused():
    with pytest.raises(ValueError, match="depth_tolerance must be metres > 0"):
        FeatureMemory(encoder=FixedFeatures(), depth_tolerance=0)


def test_segmenter_features_are_the_plain_encoders_at_one_eighth_resolution():
    encoder = SegmenterFeatures(checkpoint=CHECKPOINT)
    generator = torch.Generator().manual_seed(0)
    rgb = torch.randint(0, 256, (32, 40, 3), dtype=torch.uint8, generator=generator)
    depth = 0.5 + 3 * torch.rand(32, 40, generator=generator)
    k = torch.tensor([[20.0, 0, 19.5], [0, 20, 15.5], [0, 0, 1]])
    features = encoder(rgb, depth, k, POSE)
    assert features.shape == (encoder.channels, 4, 5)
    net, _ = load_checkpoint(CHECKPOINT)
    net.eval()
    x = net.prepare(rgb[None], depth[None], pixel_heights(depth[None], k[None], POSE[None]))
    with torch.no_grad():
        plain = net.down[1](net.down[0](net.stem(x)))[0]
    torch.testing.assert_close(features, plain, atol=1e-4, rtol=1e-4)


def test_the_agent_feeds_its_memory_every_observation():
    from mass_rl.agent import MassAgent
    from mass_rl.search import make_search_policy

    memory = FeatureMemory(encoder=SegmenterFeatures(checkpoint=CHECKPOINT))
    sim = RearrangeSim(width=32, height=32, privileged=True)
    try:
        agent = MassAgent(
            segmenter=GroundTruthSegmenter(),
            search=make_search_policy("frontier"),
            feature_memory=memory,
        )
        obs = sim.reset(split_tasks("val")[0].make())
        agent.reset(obs)
        for _ in range(3):
            obs, *_ = sim.step(agent.act(obs))
        assert memory.frames(0) == 3
        agent.reset(obs)
        assert memory.frames(0) == 0
    finally:
        sim.close()
