"""SegmentationNet: shapes, input preparation, a gradient step that learns."""

from __future__ import annotations

import pytest
import torch

from mass_rl.perception.model import DEPTH_SCALE, SegmentationNet


def test_logits_at_the_input_resolution_for_odd_sizes():
    net = SegmentationNet(num_classes=7).eval()
    x = net.prepare(torch.zeros(3, 37, 50, 3, dtype=torch.uint8), torch.ones(3, 37, 50))
    assert net(x).shape == (3, 7, 37, 50)


def test_prepare_scales_colour_and_depth():
    rgb = torch.full((1, 2, 2, 3), 255, dtype=torch.uint8)
    x = SegmentationNet.prepare(rgb, torch.full((1, 2, 2), DEPTH_SCALE))
    assert x.shape == (1, 4, 2, 2) and torch.all(x == 1)


def test_a_few_steps_fit_a_two_class_image():
    torch.manual_seed(0)
    net = SegmentationNet(num_classes=2, widths=(8, 8, 8, 8))
    depth = torch.ones(4, 32, 32)
    depth[:, :, 16:] = 3.0  # the right half is farther: class 1
    label = (depth > 2).long()
    x = net.prepare(torch.zeros(4, 32, 32, 3, dtype=torch.uint8), depth)
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-2)
    losses = []
    for _ in range(30):
        loss = torch.nn.functional.cross_entropy(net(x), label)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0]


def test_bad_widths():
    with pytest.raises(ValueError, match="widths"):
        SegmentationNet(widths=(8, 8))
