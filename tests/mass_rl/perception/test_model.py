"""SegmentationNet: shapes, input preparation, a gradient step that learns."""

from __future__ import annotations

import math

import pytest
import torch

from mass_rl.mapping import world_points
from mass_rl.perception.model import DEPTH_SCALE, HEIGHT_SCALE, SegmentationNet, pixel_heights


def test_half_resolution_logits_and_full_resolution_predictions_for_odd_sizes():
    net = SegmentationNet(num_classes=7).eval()
    ones = torch.ones(3, 37, 50)
    x = net.prepare(torch.zeros(3, 37, 50, 3, dtype=torch.uint8), ones, ones)
    logits = net(x)
    assert logits.shape == (3, 7, 19, 25)
    label = torch.arange(37 * 50).reshape(1, 37, 50)
    assert net.targets(label).shape == (1, 19, 25) and net.targets(label)[0, 1, 1] == 2 * 50 + 2
    confidence, index = net.predict(x)
    assert index.shape == confidence.shape == (3, 37, 50)
    # The other pixels take a neighbour's prediction: tests/mass_rl/perception/test_upsampling.py.
    assert torch.equal(index[:, ::2, ::2], logits.argmax(1))
    torch.testing.assert_close(confidence[:, ::2, ::2], logits.softmax(1).amax(1))


def test_confidence_is_the_softmax_top_even_for_logits_far_apart():
    net = SegmentationNet(num_classes=3).eval()
    logits = torch.tensor([0.0, -500.0, 1.0]).view(1, 3, 1, 1).expand(1, 3, 4, 4)
    net.forward = lambda x: logits  # the clamp before exp must not change the result
    confidence, index = net.predict(torch.zeros(1, 5, 8, 8))
    assert torch.all(index == 2)
    torch.testing.assert_close(confidence, torch.full((1, 8, 8), 1 / (1 + math.exp(-1))))


def test_prepare_scales_colour_and_depth():
    rgb = torch.full((1, 2, 2, 3), 255, dtype=torch.uint8)
    x = SegmentationNet.prepare(
        rgb, torch.full((1, 2, 2), DEPTH_SCALE), torch.full((1, 2, 2), HEIGHT_SCALE)
    )
    assert x.shape == (1, 5, 2, 2) and torch.all(x == 1)


def test_pixel_heights_agree_with_the_map_back_projection():
    k = torch.tensor([[100.0, 0, 50], [0, 100, 40], [0, 0, 1]])
    pose = torch.tensor([0.3, -0.2, 0.9, 0.7, math.radians(30)])
    depth = torch.rand(80, 100, generator=torch.Generator().manual_seed(0)) * 3 + 0.5
    points, _ = world_points(depth, k, pose)
    heights = pixel_heights(depth[None], k[None], pose[None])[0]
    torch.testing.assert_close(heights.flatten(), points[2], atol=1e-5, rtol=0)


def test_a_few_steps_fit_a_two_class_image():
    torch.manual_seed(0)
    net = SegmentationNet(num_classes=2, widths=(8, 8, 8, 8))
    depth = torch.ones(4, 32, 32)
    depth[:, :, 16:] = 3.0  # the right half is farther: class 1
    label = (depth > 2).long()
    x = net.prepare(torch.zeros(4, 32, 32, 3, dtype=torch.uint8), depth, torch.ones_like(depth))
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-2)
    losses = []
    for _ in range(30):
        loss = torch.nn.functional.cross_entropy(net(x), net.targets(label))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0]


def test_bad_widths():
    with pytest.raises(ValueError, match="widths"):
        SegmentationNet(widths=(8, 8))
    with pytest.raises(ValueError, match="head_width"):
        SegmentationNet(head_width=0)
    with pytest.raises(ValueError, match="context_blocks"):
        SegmentationNet(context_blocks=-1)


def test_image_pooling_adds_one_feature_of_the_whole_image_to_every_context_pixel():
    torch.manual_seed(0)
    plain = SegmentationNet(num_classes=3, widths=(4, 4, 4, 4), head_width=4).eval()
    pooled = SegmentationNet(num_classes=3, widths=(4, 4, 4, 4), head_width=4, image_pooling=True)
    pooled.eval()
    assert pooled.load_state_dict(plain.state_dict(), strict=False).unexpected_keys == []
    x = torch.rand(2, 5, 64, 64)
    with torch.no_grad():
        pooled.pooling[1].weight.zero_()
        pooled.pooling[1].bias.fill_(-1.0)  # the ReLU then adds 0
        torch.testing.assert_close(pooled(x), plain(x))
        pooled.pooling[1].bias.fill_(1.0)
        assert not torch.allclose(pooled(x), plain(x))
        pooled.pooling[1].weight.fill_(0.5)
        features = torch.rand(2, 4, 4, 4)
        image_feature = pooled.pooling(features)  # one per image, added at every pixel
        assert image_feature.shape == (2, 4, 1, 1)
        features[0, :, 0, 0] += 1.0
        moved = pooled.pooling(features) - image_feature
        assert moved[0].abs().max() > 0 and moved[1].abs().max() == 0
    assert pooled.architecture["image_pooling"] and not plain.architecture["image_pooling"]


def test_context_blocks_are_residual_refinements_of_the_plain_network():
    torch.manual_seed(0)
    plain = SegmentationNet(num_classes=3, widths=(4, 4, 4, 4), head_width=4).eval()
    deep = SegmentationNet(num_classes=3, widths=(4, 4, 4, 4), head_width=4, context_blocks=2)
    deep.eval()
    assert deep.load_state_dict(plain.state_dict(), strict=False).unexpected_keys == []
    x = torch.rand(1, 5, 64, 64)
    with torch.no_grad():
        for block in deep.context:
            block.block[-2].weight.zero_()  # the last BatchNorm: the branch then adds 0
            block.block[-2].bias.zero_()
        torch.testing.assert_close(deep(x), plain(x))
        deep.context[0].block[-2].bias.fill_(1.0)
        assert deep(x).shape == plain(x).shape and not torch.allclose(deep(x), plain(x))
