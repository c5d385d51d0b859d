"""A compact RGB-D encoder-decoder for per-pixel classes, small enough for a CPU.

Why not Mask R-CNN (the paper's) or a torchvision segmentation model: none
can be downloaded pretrained here, Mask R-CNN will not train on two CPU
cores, and even torchvision's smallest (LR-ASPP MobileNetV3) infers several
times slower than the simulator renders a frame on one thread.

This U-Net of depthwise-separable blocks sees RGB, depth and each pixel's
height above the floor (from depth, intrinsics and the camera's pose).
Geometry separates what colour alone confuses: furniture types share the same
wood colours, and a table top's height is a cue a 1x1 filter reads at once.

It predicts at half resolution: each output pixel is the class of the input
pixel at twice its coordinates (``labels[..., ::2, ::2]``, see
:meth:`SegmentationNet.targets`), and :meth:`SegmentationNet.predict` brings
the argmax and its probability to the input resolution with
:func:`~mass_rl.perception.upsampling.guided_upsample`, each pixel taking the
prediction of the neighbour whose input is most like its own. Upsampling 66
channels of logits and taking their softmax at the input resolution would
cost three times the network itself on a CPU; the guided choice costs about
0.5 ms a 224 x 224 frame, a fifteenth of the network.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
from torch import nn
from torch.nn import functional as F
from torch.nn.utils.fusion import fuse_conv_bn_eval

from envs.classes import CLASSES
from mass_rl.mapping.projection import pixel_rays
from mass_rl.perception.upsampling import guided_upsample

__all__ = ["ARCHITECTURE", "SegmentationNet", "fold_batch_norms", "pixel_heights"]

DEPTH_SCALE = 5.0  # metres to roughly unit range (rooms are at most 8 m across)
HEIGHT_SCALE = 2.0  # metres to roughly unit range (ceilings are at 2.6 m)
INPUTS = 5  # RGB, depth, height
# The shape options besides num_classes: what configs set and checkpoints store.
ARCHITECTURE = ("widths", "head_width", "context_blocks", "image_pooling")


def pixel_heights(
    depth: torch.Tensor, intrinsics: torch.Tensor, pose: torch.Tensor
) -> torch.Tensor:
    """Height above the floor of each pixel's surface point (the camera's where depth is 0).

    Args:
        depth: ``(B, H, W)`` planar depth, metres.
        intrinsics: ``(B, 3, 3)`` the cameras' ``K``.
        pose: ``(B, 5)`` camera poses ``(x, y, z, yaw, pitch)``; ``z`` is the
            camera's height above the floor (as in the observation ``pose``).

    Returns:
        float32 ``(B, H, W)`` heights in metres.

    Examples:
        >>> k = torch.tensor([[[1.0, 0, 0.5], [0, 1, 0.5], [0, 0, 1]]])
        >>> pose = torch.tensor([[0.0, 0, 1.5, 0, 0]])  # level camera, 1.5 m high
        >>> pixel_heights(torch.full((1, 2, 2), 2.0), k, pose)[0].tolist()  # rows above, below
        [[2.5, 2.5], [0.5, 0.5]]
    """
    b, h, w = depth.shape
    ray_down = torch.stack([pixel_rays(k, h, w)[1] for k in intrinsics]).view(b, h, w)
    pitch = pose[:, 4].to(torch.float32).view(b, 1, 1)
    camera = pose[:, 2].to(torch.float32).view(b, 1, 1)
    # z of R @ (x, y, 1) * depth: the image's y points down, pitch > 0 looks down.
    return camera - depth.to(torch.float32) * (ray_down * pitch.cos() + pitch.sin())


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


class _Residual(nn.Module):
    """``x + block(x)``: a separable block that refines without changing the shape."""

    def __init__(self, channels: int):
        super().__init__()
        self.block = _separable(channels, channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.block(x)


class SegmentationNet(nn.Module):
    """RGB-D in, per-pixel class logits out, at half resolution.

    Args:
        num_classes: keyword-only; output classes (default ``len(envs.CLASSES)``).
        widths: keyword-only; encoder channels at 1/2, 1/4, 1/8 and 1/16 resolution.
        head_width: keyword-only; channels of the last decoder block (1/2
            resolution), from which a 1x1 convolution gives the logits.
        context_blocks: keyword-only; residual separable blocks at 1/16
            resolution, after the encoder. At 224 x 224 that is 14 x 14
            pixels: each block costs little time but widens what a pixel
            sees by 32 input pixels (whole furniture, not only its texture).
        image_pooling: keyword-only; add to every 1/16-resolution pixel a feature
            of the whole image (its mean, through a 1x1 convolution and a ReLU:
            the image-level features of DeepLabv3, Chen et al. 2017), so a pixel
            knows what room it is in (shelves are in kitchens, bookshelves not).

    Examples:
        >>> net = SegmentationNet().eval()
        >>> rgb = torch.zeros(2, 64, 64, 3, dtype=torch.uint8)
        >>> x = net.prepare(rgb, torch.ones(2, 64, 64), torch.ones(2, 64, 64))
        >>> net(x).shape
        torch.Size([2, 66, 32, 32])
        >>> confidence, index = net.predict(x)
        >>> index.shape
        torch.Size([2, 64, 64])
    """

    def __init__(
        self,
        *,
        num_classes: int = len(CLASSES),
        widths: Sequence[int] = (24, 48, 64, 96),
        head_width: int = 48,
        context_blocks: int = 0,
        image_pooling: bool = False,
    ):
        super().__init__()
        if len(widths) != 4 or min(widths) <= 0:
            raise ValueError(f"widths must be 4 positive channel counts, got {widths!r}")
        if int(head_width) <= 0:
            raise ValueError(f"head_width must be a positive channel count, got {head_width!r}")
        if int(context_blocks) < 0:
            raise ValueError(f"context_blocks must be >= 0, got {context_blocks!r}")
        w1, w2, w3, w4 = widths
        self.num_classes = int(num_classes)
        self.widths = tuple(int(w) for w in widths)
        self.head_width = int(head_width)
        self.context_blocks = int(context_blocks)
        self.image_pooling = bool(image_pooling)
        self.stem = nn.Sequential(_conv(INPUTS, w1, stride=2), _separable(w1, w1))
        self.down = nn.ModuleList(
            [
                _separable(w1, w2, stride=2),
                _separable(w2, w3, stride=2),
                _separable(w3, w4, stride=2),
            ]
        )
        self.context = nn.Sequential(*(_Residual(w4) for _ in range(self.context_blocks)))
        self.pooling = (
            nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Conv2d(w4, w4, 1), nn.ReLU(inplace=True))
            if self.image_pooling
            else None
        )
        self.up = nn.ModuleList(
            [_separable(w4 + w3, w3), _separable(w3 + w2, w2), _separable(w2 + w1, head_width)]
        )
        self.head = nn.Conv2d(head_width, self.num_classes, 1)

    @property
    def architecture(self) -> dict[str, Any]:
        """The shape options (:data:`ARCHITECTURE`) of this network, as keywords."""
        return {name: getattr(self, name) for name in ARCHITECTURE}

    @classmethod
    def from_options(cls, options: Mapping[str, Any], **kwargs: Any) -> SegmentationNet:
        """The network of the shape options found in ``options`` (a config or a checkpoint).

        Options absent from ``options`` take their defaults (checkpoints saved before
        an option existed lack it); ``kwargs`` go to the constructor as they are.
        """
        return cls(**{name: options[name] for name in ARCHITECTURE if name in options}, **kwargs)

    @staticmethod
    def prepare(rgb: torch.Tensor, depth: torch.Tensor, height: torch.Tensor) -> torch.Tensor:
        """uint8 ``(B, H, W, 3)`` RGB, ``(B, H, W)`` depth and height (metres) to the input.

        Returns:
            float32 ``(B, 5, H, W)``; see :func:`pixel_heights` for ``height``.
        """
        image = rgb.permute(0, 3, 1, 2).to(torch.float32).div_(255.0)
        geometry = [
            depth.unsqueeze(1).to(torch.float32) / DEPTH_SCALE,
            height.unsqueeze(1).to(torch.float32) / HEIGHT_SCALE,
        ]
        return torch.cat([image, *geometry], 1)

    @staticmethod
    def targets(label: torch.Tensor) -> torch.Tensor:
        """The labels of the output pixels: ``label[..., ::2, ::2]`` of ``(..., H, W)`` labels."""
        return label[..., ::2, ::2]

    @torch.no_grad()
    def predict(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Softmax confidence and class index at the input resolution, both ``(B, H, W)``.

        Each pixel takes those of the predicted pixel nearby most like it in
        ``x`` (:func:`~mass_rl.perception.upsampling.guided_upsample`).
        """
        # The softmax's top value is 1 / sum(exp(logit - top logit)), over the last
        # dimension of the (B, h, w, C) view: contiguous for channels-last logits. Logits
        # over 80 below the top add under 1e-34 but would make exp return float32
        # denormals, several times slower: together 3x faster than softmax(1).max(1).
        logits = self(x).permute(0, 2, 3, 1)
        top, index = logits.max(-1)
        gaps = (logits - top.unsqueeze(-1)).clamp_(min=-80.0)
        return guided_upsample(gaps.exp_().sum(-1).reciprocal_(), index, x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, 5, H, W)`` input (see :meth:`prepare`) to ``(B, C, ceil(H / 2), ceil(W / 2))``."""
        skips = [self.stem(x)]
        for block in self.down:
            skips.append(block(skips[-1]))
        y = self.context(skips.pop())
        if self.pooling is not None:
            y = y + self.pooling(y)
        for block in self.up:
            skip = skips.pop()
            y = F.interpolate(y, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            y = block(torch.cat([y, skip], 1))
        return self.head(y)


def fold_batch_norms(module: nn.Module) -> nn.Module:
    """Fold every BatchNorm that follows a convolution into it, in place (inference only).

    The folded network computes the same function in eval mode with one pass
    less per block (``torch.nn.utils.fusion.fuse_conv_bn_eval``).

    Returns:
        ``module``, in eval mode.
    """
    module.eval()
    for name, child in module.named_children():
        if isinstance(child, nn.Sequential):
            setattr(module, name, _fold_sequential(child))
        else:
            fold_batch_norms(child)
    return module


def _fold_sequential(seq: nn.Sequential) -> nn.Sequential:
    out: list[nn.Module] = []
    for layer in seq:
        if isinstance(layer, nn.BatchNorm2d) and out and isinstance(out[-1], nn.Conv2d):
            out[-1] = fuse_conv_bn_eval(out[-1], layer)
        elif isinstance(layer, nn.Sequential):
            out.append(_fold_sequential(layer))
        else:
            out.append(fold_batch_norms(layer))
    return nn.Sequential(*out)
