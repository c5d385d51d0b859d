"""A compact RGB-D encoder-decoder for per-pixel classes, small enough for a CPU.

Why not Mask R-CNN (the paper's) or a torchvision segmentation model: none
can be downloaded pretrained here, Mask R-CNN will not train on two CPU
cores, and even torchvision's smallest (LR-ASPP MobileNetV3) infers several
times slower than the simulator renders a frame on one thread. This U-Net of
depthwise-separable blocks sees RGB and depth (geometry separates what
colour alone confuses), works at 1/2 resolution inside, and returns logits
at the input resolution.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn
from torch.nn import functional as F

from envs.classes import CLASSES

__all__ = ["SegmentationNet"]

DEPTH_SCALE = 5.0  # metres to roughly unit range (rooms are at most 8 m across)


def _conv(cin: int, cout: int, *, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


def _separable(cin: int, cout: int, *, stride: int = 1) -> nn.Sequential:
    """Depthwise 3x3 then pointwise 1x1: about a ninth of a full 3x3's multiply-adds."""
    return nn.Sequential(
        nn.Conv2d(cin, cin, 3, stride=stride, padding=1, groups=cin, bias=False),
        nn.BatchNorm2d(cin),
        nn.ReLU(inplace=True),
        nn.Conv2d(cin, cout, 1, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class SegmentationNet(nn.Module):
    """RGB-D in, per-pixel class logits out.

    Args:
        num_classes: keyword-only; output classes (default ``len(envs.CLASSES)``).
        widths: keyword-only; channels at 1/2, 1/4, 1/8 and 1/16 resolution.

    Examples:
        >>> net = SegmentationNet().eval()
        >>> rgb = torch.zeros(2, 64, 64, 3, dtype=torch.uint8)
        >>> net(net.prepare(rgb, torch.ones(2, 64, 64))).shape
        torch.Size([2, 66, 64, 64])
    """

    def __init__(
        self, *, num_classes: int = len(CLASSES), widths: Sequence[int] = (16, 32, 64, 96)
    ):
        super().__init__()
        if len(widths) != 4 or min(widths) <= 0:
            raise ValueError(f"widths must be 4 positive channel counts, got {widths!r}")
        w1, w2, w3, w4 = widths
        self.num_classes = int(num_classes)
        self.widths = tuple(int(w) for w in widths)
        self.stem = _conv(4, w1, stride=2)
        self.down = nn.ModuleList(
            [
                _separable(w1, w2, stride=2),
                _separable(w2, w3, stride=2),
                _separable(w3, w4, stride=2),
            ]
        )
        self.up = nn.ModuleList(
            [_separable(w4 + w3, w3), _separable(w3 + w2, w2), _separable(w2 + w1, w1)]
        )
        self.head = nn.Conv2d(w1, self.num_classes, 1)

    @staticmethod
    def prepare(rgb: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        """uint8 ``(B, H, W, 3)`` RGB and ``(B, H, W)`` metres to the ``(B, 4, H, W)`` input."""
        image = rgb.permute(0, 3, 1, 2).to(torch.float32).div_(255.0)
        return torch.cat([image, depth.unsqueeze(1).to(torch.float32) / DEPTH_SCALE], 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, 4, H, W)`` input (see :meth:`prepare`) to ``(B, C, H, W)`` logits."""
        size = x.shape[-2:]
        skips = [self.stem(x)]
        for block in self.down:
            skips.append(block(skips[-1]))
        y = skips.pop()
        for block in self.up:
            skip = skips.pop()
            y = F.interpolate(y, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            y = block(torch.cat([y, skip], 1))
        return F.interpolate(self.head(y), size=size, mode="bilinear", align_corners=False)
