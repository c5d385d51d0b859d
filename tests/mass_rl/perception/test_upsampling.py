"""guided_upsample: the compiled kernel against its tensor twin, and what the guide does."""

from __future__ import annotations

import pytest
import torch

from mass_rl.perception.upsampling import _guided_upsample_torch, guided_upsample


def _inputs(b: int, c: int, height: int, width: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    h, w = (height + 1) // 2, (width + 1) // 2
    guide = torch.rand(b, c, height, width, generator=g)
    index = torch.randint(0, 66, (b, h, w), generator=g)
    return torch.rand(b, h, w, generator=g), index, guide


@pytest.mark.parametrize("shape", [(1, 5, 64, 64), (3, 5, 37, 50), (2, 2, 1, 1), (1, 3, 2, 3)])
def test_the_kernel_matches_its_tensor_twin_bit_for_bit(shape):
    confidence, index, guide = _inputs(*shape)
    guide[0, 0, :4, :4] = 0.5  # a flat patch: ties between candidates
    kernel = guided_upsample(confidence, index, guide)
    twin = _guided_upsample_torch(confidence, index, guide)
    assert torch.equal(kernel[0], twin[0]) and torch.equal(kernel[1], twin[1])


def test_channels_last_guides_give_the_same_result():
    confidence, index, guide = _inputs(2, 5, 30, 31)
    nhwc = guide.contiguous(memory_format=torch.channels_last)
    assert torch.equal(
        guided_upsample(confidence, index, guide)[1], guided_upsample(confidence, index, nhwc)[1]
    )


def test_predicted_pixels_keep_their_own_prediction():
    confidence, index, guide = _inputs(2, 5, 21, 16, seed=1)
    out_confidence, out_index = guided_upsample(confidence, index, guide)
    assert torch.equal(out_index[:, ::2, ::2], index)
    assert torch.equal(out_confidence[:, ::2, ::2], confidence)


def test_a_uniform_guide_repeats_each_prediction_over_its_block():
    confidence, index, _ = _inputs(1, 1, 7, 9)
    _, out = guided_upsample(confidence, index, torch.zeros(1, 1, 7, 9))
    repeated = index.repeat_interleave(2, 1).repeat_interleave(2, 2)[:, :7, :9]
    assert torch.equal(out, repeated)


def test_a_stripe_between_predicted_pixels_follows_the_colour_edge():
    """Columns 3-4 are bright; repetition would shift the stripe to columns 4-5."""
    guide = torch.zeros(1, 3, 8, 8)
    guide[:, :, :, 3:5] = 1.0
    index = torch.zeros(1, 4, 4, dtype=torch.int64)
    index[:, :, 2] = 7  # the prediction at column 4
    _, out = guided_upsample(torch.ones(1, 4, 4), index, guide)
    assert torch.all(out[0, :, 3:5] == 7)
    assert torch.all(out[0, :, :3] == 0) and torch.all(out[0, :, 5:] == 0)


def test_mismatched_shapes_are_refused():
    confidence, index, guide = _inputs(1, 5, 10, 10)
    with pytest.raises(ValueError, match=r"ceil\(H / 2\)"):
        guided_upsample(confidence, index, guide[..., :8])
