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

import functools
from collections.abc import Mapping, Sequence
from typing import Any

import numba
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F
from torch.nn.utils.fusion import fuse_conv_bn_eval

from envs.classes import CLASSES
from mass_rl.mapping.projection import pixel_rays
from mass_rl.perception.upsampling import guided_upsample

__all__ = ["ARCHITECTURE", "InferenceNet", "SegmentationNet", "fold_batch_norms", "pixel_heights"]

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
        return guided_upsample(*_top_softmax(self(x)), x)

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


def _top_softmax(
    logits: torch.Tensor, *, in_place: bool = False
) -> tuple[torch.Tensor, torch.Tensor]:
    """The softmax's top value and its class, both ``(B, h, w)``, of ``(B, C, h, w)`` logits.

    The top value is 1 / sum(exp(logit - top logit)), over the last dimension of the
    (B, h, w, C) view: contiguous for channels-last logits. Logits over 80 below the
    top add under 1e-34 but would make exp return float32 denormals, several times
    slower: together 3x faster than softmax(1).max(1). ``in_place`` reuses the logits'
    memory (their owner must not need them after).
    """
    logits = logits.permute(0, 2, 3, 1)
    if logits.is_contiguous() and logits.device.type == "cpu" and logits.dtype == torch.float32:
        # torch's max over the last dimension tracks its index element by element, 3x
        # slower on a CPU than this loop, which gives the same values and indices.
        top, index = (
            torch.from_numpy(a).view(logits.shape[:-1])
            for a in _max_last(logits.detach().reshape(-1, logits.shape[-1]).numpy())
        )
    else:
        top, index = logits.max(-1)
    gaps = logits.sub_(top.unsqueeze(-1)) if in_place else logits - top.unsqueeze(-1)
    return gaps.clamp_(min=-80.0).exp_().sum(-1).reciprocal_(), index


@numba.njit(cache=True, nogil=True)
def _max_last(rows):
    """``torch.max(rows, -1)`` of a ``(N, C)`` float32 array: values and int64 indices.

    As torch: the first of equal maxima, and a NaN is the maximum (its first one).
    """
    n, c = rows.shape
    top = np.empty(n, np.float32)
    index = np.zeros(n, np.int64)
    for i in range(n):
        best, k, nan = rows[i, 0], 0, False
        for j in range(1, c):
            v = rows[i, j]
            nan |= v != v
            if v > best:  # never true once best is NaN (a NaN first stays the maximum)
                best, k = v, j
        if nan and best == best:  # a NaN after the first element: the first NaN wins
            for j in range(1, c):
                if rows[i, j] != rows[i, j]:
                    best, k = rows[i, j], j
                    break
        top[i], index[i] = best, k
    return top, index


class _FusedConv:
    """One convolution and the ReLU after it (or none) as one oneDNN primitive.

    ``torch.ops.mkldnn._convolution_pointwise`` on weights packed once for it (oneDNN's
    blocked layout) is what ``torch.compile``'s CPU backend lowers a convolution and its
    activation to; here it is called without a compiler.
    """

    def __init__(self, conv: nn.Conv2d, relu: bool):
        if conv.padding_mode != "zeros" or isinstance(conv.padding, str):
            raise ValueError("only explicit zero padding is fused")
        self.padding, self.stride = list(conv.padding), list(conv.stride)
        self.dilation, self.groups = list(conv.dilation), conv.groups
        self.attr = "relu" if relu else "none"
        weight = conv.weight.detach().contiguous(memory_format=torch.channels_last)
        self.weight = torch.ops.mkldnn._reorder_convolution_weight(
            weight, self.padding, self.stride, self.dilation, self.groups
        )
        self.bias = None if conv.bias is None else conv.bias.detach()

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        return torch.ops.mkldnn._convolution_pointwise(
            x,
            self.weight,
            self.bias,
            self.padding,
            self.stride,
            self.dilation,
            self.groups,
            self.attr,
            [],
            "",
        )


def _fused_steps(module: nn.Module) -> list:
    """The callables that compute ``module`` (a folded Sequential), each Conv2d + ReLU fused."""
    if not isinstance(module, nn.Sequential):
        return [module]
    layers, steps = list(module), []
    for i, layer in enumerate(layers):
        if isinstance(layer, nn.ReLU) and i > 0 and isinstance(layers[i - 1], nn.Conv2d):
            continue  # fused into the convolution before it
        if isinstance(layer, nn.Conv2d):
            relu = i + 1 < len(layers) and isinstance(layers[i + 1], nn.ReLU)
            steps.append(_FusedConv(layer, relu))
        elif isinstance(layer, nn.Sequential):
            steps += _fused_steps(layer)
        else:
            steps.append(layer)
    return steps


def _upsample_and_cat(y: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
    """``cat([upsample(y), skip])``, holding neither part after (freed at once: less memory)."""
    size = skip.shape[-2:]
    return torch.cat([F.interpolate(y, size=size, mode="bilinear", align_corners=False), skip], 1)


def _run(steps: list, x: torch.Tensor) -> torch.Tensor:
    for step in steps:
        x = step(x)
    return x


class InferenceNet(nn.Module):
    """A :class:`SegmentationNet` for inference only: its function in fewer, faster steps.

    BatchNorm folded into the convolutions (:func:`fold_batch_norms`), NHWC
    memory, and, where torch's oneDNN (``torch.ops.mkldnn``) is there and
    passes a check against the plain network at construction, every
    convolution run with its ReLU as one oneDNN primitive on pre-packed weights.
    That also takes the 1 x 1 convolutions off the generic path torch gives them
    on one thread (``_slow_conv2d_forward``, with a bias copy): on an AVX2 CPU,
    about 15% off the network's time on one thread (and with :meth:`predict`'s
    top-class loop and in-place softmax, about a quarter off a 224 x 224 frame's
    inference: ``benchmarks/perception.py``). Elsewhere (no oneDNN, another
    device or dtype, gradients enabled, or a failed check) it runs the folded
    network as it is. Outputs match the plain network's to float32 rounding
    (oneDNN sums in another order), and are the same for the same input, call
    after call and process after process.

    ``prepare``, ``predict``, ``targets``, ``num_classes`` and ``architecture``
    are those of :class:`SegmentationNet`, so code that evaluates one evaluates
    the other; :meth:`prepare` returns NHWC memory, :meth:`predict` reuses the
    logits' memory. ``net`` is the folded network itself.

    Args:
        net: the trained network; it is folded in place (and put in eval mode).

    Examples:
        >>> fast = InferenceNet(SegmentationNet(widths=(8, 8, 8, 8), head_width=8))
        >>> rgb = torch.zeros(1, 32, 32, 3, dtype=torch.uint8)
        >>> x = fast.prepare(rgb, torch.ones(1, 32, 32), torch.ones(1, 32, 32))
        >>> with torch.inference_mode():
        ...     fast.predict(x)[1].shape
        torch.Size([1, 32, 32])
    """

    def __init__(self, net: SegmentationNet):
        super().__init__()
        self.net = fold_batch_norms(net).to(memory_format=torch.channels_last)
        self.num_classes = net.num_classes
        self._plan: dict[str, Any] | None = None
        self.fused = self._build_plan()

    def _build_plan(self) -> bool:
        """Pack the weights into fused steps and check them: whether the fast path is on.

        The packed weights are copies: :meth:`load_state_dict`, ``.to`` and unpickling
        (they do not pickle) build them again.
        """
        self._plan, net = None, self.net
        mkldnn = torch.backends.mkldnn
        if not (mkldnn.is_available() and mkldnn.enabled):
            return False
        if any(p.device.type != "cpu" or p.dtype != torch.float32 for p in net.parameters()):
            return False
        try:
            self._plan = {
                "stem": _fused_steps(net.stem),
                "down": [_fused_steps(block) for block in net.down],
                "context": [_fused_steps(block.block) for block in net.context],
                "pooling": None if net.pooling is None else _fused_steps(net.pooling),
                "up": [_fused_steps(block) for block in net.up],
                "head": _fused_steps(nn.Sequential(net.head)),
            }
            agrees = self._agrees_with_plain()
        except Exception:  # no oneDNN fusion in this torch or on this CPU: the plain path
            agrees = False
        if not agrees:
            self._plan = None
        return agrees

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_plan": None}

    def __setstate__(self, state: dict[str, Any]) -> None:
        super().__setstate__(state)
        self.fused = self._build_plan()

    def load_state_dict(self, *args: Any, **kwargs: Any) -> Any:
        """:meth:`torch.nn.Module.load_state_dict`, then the fused steps packed again."""
        result = super().load_state_dict(*args, **kwargs)
        self.fused = self._build_plan()
        return result

    def _apply(self, fn: Any, *args: Any, **kwargs: Any) -> InferenceNet:
        super()._apply(fn, *args, **kwargs)  # .to(), .float(), ...: the weights are new
        self.fused = self._build_plan()
        return self

    @property
    def architecture(self) -> dict[str, Any]:
        """The shape options of the network (see :attr:`SegmentationNet.architecture`)."""
        return self.net.architecture

    targets = staticmethod(SegmentationNet.targets)

    @staticmethod
    def prepare(rgb: torch.Tensor, depth: torch.Tensor, height: torch.Tensor) -> torch.Tensor:
        """:meth:`SegmentationNet.prepare`'s values, laid out channels-last (NHWC) at once."""
        image = rgb.to(torch.float32).div_(255.0)
        geometry = [
            depth.unsqueeze(-1).to(torch.float32) / DEPTH_SCALE,
            height.unsqueeze(-1).to(torch.float32) / HEIGHT_SCALE,
        ]
        return torch.cat([image, *geometry], -1).permute(0, 3, 1, 2)

    @torch.no_grad()
    def predict(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`SegmentationNet.predict` of the folded network."""
        return guided_upsample(*_top_softmax(self(x), in_place=True), x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The folded network's logits (see :meth:`SegmentationNet.forward`)."""
        if (
            self._plan is None
            or torch.is_grad_enabled()
            or x.device.type != "cpu"
            or x.dtype != torch.float32
            or x.numel() == 0
        ):
            return self.net(x)
        return self._fused_forward(x.contiguous(memory_format=torch.channels_last))

    @torch.no_grad()
    def encode(self, x: torch.Tensor, *, stages: int) -> list[torch.Tensor]:
        """The encoder's activations: the stem's (1/2 resolution), then ``stages`` downsamplings'.

        Args:
            x: ``(B, 5, H, W)`` input (see :meth:`prepare`).
            stages: keyword-only; downsampling blocks to run, 0 to 3 (3: the whole
                encoder, as :meth:`forward` runs it).

        Returns:
            ``stages + 1`` tensors, at 1/2, 1/4, ... of the input's resolution.
        """
        if not 0 <= stages <= len(self.net.down):
            raise ValueError(f"stages must be 0 to {len(self.net.down)}, got {stages!r}")
        if self._plan is None or x.device.type != "cpu" or x.dtype != torch.float32:
            blocks = [self.net.stem, *self.net.down[:stages]]
        else:
            plan = self._plan
            blocks = [functools.partial(_run, steps) for steps in [plan["stem"], *plan["down"]]]
            blocks = blocks[: stages + 1]
            x = x.contiguous(memory_format=torch.channels_last)
        skips = [blocks[0](x)]
        for block in blocks[1:]:
            skips.append(block(skips[-1]))
        return skips

    def _fused_forward(self, x: torch.Tensor) -> torch.Tensor:
        """:meth:`SegmentationNet.forward`, step for step, on the fused convolutions."""
        plan = self._plan
        skips = self.encode(x, stages=len(plan["down"]))
        y = skips.pop()
        for steps in plan["context"]:
            y = y + _run(steps, y)
        if plan["pooling"] is not None:
            y = y + _run(plan["pooling"], y)
        for steps in plan["up"]:
            y = _run(steps, _upsample_and_cat(y, skips.pop()))
        return _run(plan["head"], y)

    @torch.inference_mode()
    def _agrees_with_plain(self) -> bool:
        """Whether the fused steps give the folded network's logits on a seeded input."""
        generator = torch.Generator().manual_seed(0)
        x = torch.rand(2, INPUTS, 40, 36, generator=generator)
        x = x.contiguous(memory_format=torch.channels_last)
        plain, fused = self.net(x), self._fused_forward(x)
        if plain.shape != fused.shape:
            return False
        return float((plain - fused).abs().max()) <= 1e-4 * (1.0 + float(plain.abs().max()))
