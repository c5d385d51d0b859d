"""Full-resolution classes from the network's half-resolution ones, guided by its input.

:class:`~mass_rl.perception.model.SegmentationNet` predicts the class of every
second pixel (``(2i, 2j)``). Repeating each prediction over its 2 x 2 block
puts every object boundary up to a pixel off and drops objects one or two
pixels thin: even the ground-truth labels, subsampled and repeated, score
only 0.86 mIoU at 224 x 224. Here each pixel instead takes the prediction of
the one among its 3 x 3 nearest predicted pixels whose input (colour, depth,
height) is most like its own: the subsampled ground truth then scores 0.99,
and a trained model's mIoU rises by about 0.06 (docs/perception.md).

This is joint upsampling in the sense of Kopf et al. (2007), joint bilateral
upsampling, with the nearest neighbour in (input, position) space instead of
a weighted vote: a vote would need all class probabilities of nine pixels per
pixel, nine times the softmax. No library upsamples labels this way (OpenCV's
joint filters smooth images), so the loop is written here and compiled with
numba on the CPU; its tensor twin is the path on other devices, and the
tests hold the two to the bit.
"""

from __future__ import annotations

import numba
import numpy as np
import torch
from torch.nn import functional as F

__all__ = ["SPATIAL_WEIGHT", "guided_upsample"]

# Per squared pixel between a pixel and a predicted pixel: a small prior toward the nearer
# one, which also settles ties. In input units (colour in [0, 1]), so 1 pixel ~ 0.03 colour.
SPATIAL_WEIGHT = 1e-3
# Predicted pixels a pixel chooses from: its own 2 x 2 block's and the eight around it.
_NEIGHBOURS = tuple((dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1))


def guided_upsample(
    confidence: torch.Tensor, index: torch.Tensor, guide: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Each pixel's class and confidence: those of the predicted pixel most like it.

    Predicted pixel ``(i, j)`` stands at input pixel ``(2i, 2j)``; a pixel's
    candidates are the predicted pixels ``(y // 2 + di, x // 2 + dj)``,
    ``di, dj`` in -1..1, and its distance to one is the squared difference of
    their ``guide`` vectors plus :data:`SPATIAL_WEIGHT` times their squared
    pixel distance. Ties go to the first candidate in row-major order, so a
    uniform guide gives the 2 x 2 repetition, and every predicted pixel keeps
    its own prediction.

    Args:
        confidence: float32 ``(B, h, w)`` at half resolution.
        index: int64 ``(B, h, w)`` class indices at half resolution.
        guide: float32 ``(B, C, H, W)``, ``h == ceil(H / 2)`` and ``w == ceil(W / 2)``
            (the network input: see :meth:`SegmentationNet.prepare`).

    Returns:
        ``(confidence, index)``, both ``(B, H, W)``.

    Examples:
        >>> guide = torch.zeros(1, 1, 2, 4)
        >>> guide[..., 1:] = 1.0  # a colour edge between columns 0 and 1
        >>> index = torch.tensor([[[3, 5]]])  # predictions at columns 0 and 2
        >>> guided_upsample(torch.ones(1, 1, 2), index, guide)[1].tolist()
        [[[3, 5, 5, 5], [3, 5, 5, 5]]]
    """
    b, _, height, width = guide.shape
    h, w = (height + 1) // 2, (width + 1) // 2
    if index.shape != (b, h, w) or confidence.shape != index.shape:
        raise ValueError(
            f"confidence and index must be (B, ceil(H / 2), ceil(W / 2)) for a guide "
            f"{tuple(guide.shape)}; got {tuple(confidence.shape)} and {tuple(index.shape)}"
        )
    guide, confidence = guide.detach().to(torch.float32), confidence.detach()
    if guide.device.type != "cpu":
        return _guided_upsample_torch(confidence, index, guide)
    # The guide as four contiguous (C, h * w) planes per image, one per pixel parity, so
    # the kernel's inner loops run along whole planes; odd sizes are padded (the padded
    # pixels are never candidates, since candidates sit at even coordinates, and are cut).
    even = (
        guide
        if (height, width) == (2 * h, 2 * w)
        else F.pad(guide, (0, 2 * w - width, 0, 2 * h - height))
    )
    planes = even.view(b, -1, h, 2, w, 2).permute(0, 3, 5, 1, 2, 4).reshape(b, 2, 2, -1, h * w)
    planes = planes.numpy()
    out_confidence, out_index = _upsample(
        confidence.to(torch.float32).contiguous().numpy(),
        index.to(torch.int64).contiguous().numpy(),
        planes,
        np.float32(SPATIAL_WEIGHT),
    )
    return (
        torch.from_numpy(out_confidence)[:, :height, :width],
        torch.from_numpy(out_index)[:, :height, :width],
    )


@numba.njit(cache=True, nogil=True)
def _upsample(confidence, index, planes, spatial_weight):
    """:func:`guided_upsample` on the CPU, on ``(B, 2, 2, C, h * w)`` parity planes.

    Pixel ``(2a + py, 2b + px)`` is ``planes[:, py, px, :, a * w + b]`` and its
    candidates are the pixels of plane ``(0, 0)``; candidate ``(a + di, b + dj)``
    is then ``di * w + dj`` further along the flat plane, so one candidate offset
    is one long branch-free loop over the whole plane (it vectorises), and the
    pixels whose candidate wrapped around a row end are struck out after. Plane
    ``(0, 0)`` needs no search: its own prediction is at distance 0, every other
    at least the spatial penalty.
    """
    n_images, _, _, channels, size = planes.shape
    h, w = index.shape[1], index.shape[2]
    out_confidence = np.empty((n_images, 2 * h, 2 * w), np.float32)
    out_index = np.empty((n_images, 2 * h, 2 * w), np.int64)
    d = np.empty(size, np.float32)
    best = np.empty(size, np.float32)
    best_k = np.empty(size, np.int32)  # the candidate 3 * (di + 1) + dj + 1: one lane width
    for n in range(n_images):
        source = planes[n, 0, 0]
        out_confidence[n, ::2, ::2] = confidence[n]
        out_index[n, ::2, ::2] = index[n]
        for parity in range(1, 4):
            py, px = parity // 2, parity % 2
            pixels = planes[n, py, px]
            best[:] = np.inf
            for k in range(9):
                di, dj = k // 3 - 1, k % 3 - 1
                shift = di * w + dj
                lo, hi = max(0, -shift), min(size, size - shift)
                # Views from lo and loops from 0: numba then knows no index is negative
                # and drops its wraparound branch, which is what lets the loops vectorise.
                near, here, chosen = d[lo:hi], best[lo:hi], best_k[lo:hi]
                near[:] = 0.0
                for c in range(channels):
                    own, other = pixels[c, lo:hi], source[c, lo + shift : hi + shift]
                    for f in range(hi - lo):
                        diff = own[f] - other[f]
                        near[f] = near[f] + diff * diff
                if dj != 0:  # candidates off the row's end: the flat shift wrapped
                    for a in range(h):
                        d[a * w + (0 if dj < 0 else w - 1)] = np.inf
                penalty = spatial_weight * np.float32((2 * di - py) ** 2 + (2 * dj - px) ** 2)
                code = np.int32(k)
                for f in range(hi - lo):
                    total = near[f] + penalty
                    better = total < here[f]
                    here[f] = total if better else here[f]
                    chosen[f] = code if better else chosen[f]
            for a in range(h):
                for b in range(w):
                    k = best_k[a * w + b]
                    i, j = a + k // 3 - 1, b + k % 3 - 1
                    out_confidence[n, 2 * a + py, 2 * b + px] = confidence[n, i, j]
                    out_index[n, 2 * a + py, 2 * b + px] = index[n, i, j]
    return out_confidence, out_index


def _guided_upsample_torch(
    confidence: torch.Tensor, index: torch.Tensor, guide: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Tensor twin of :func:`_upsample`: the same float32 steps, candidate by candidate."""
    b, channels, height, width = guide.shape
    h, w = index.shape[-2:]
    ys = torch.arange(height, device=guide.device)[:, None]
    xs = torch.arange(width, device=guide.device)[None, :]
    best = torch.full((b, height, width), torch.inf, device=guide.device)
    best_i = torch.zeros((height, width), dtype=torch.int64, device=guide.device).expand(b, -1, -1)
    best_j = best_i
    weight = torch.tensor(SPATIAL_WEIGHT, dtype=torch.float32, device=guide.device)
    for di, dj in _NEIGHBOURS:
        i, j = ys // 2 + di, xs // 2 + dj
        inside = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        i, j = i.clamp(0, h - 1).expand(height, width), j.clamp(0, w - 1).expand(height, width)
        d = torch.zeros((b, height, width), device=guide.device)
        for c in range(channels):
            diff = guide[:, c] - guide[:, c, 2 * i, 2 * j]
            d = d + diff * diff
        d = d + weight * ((2 * i - ys) ** 2 + (2 * j - xs) ** 2).to(torch.float32)
        better = (d < best) & inside
        best = torch.where(better, d, best)
        best_i, best_j = torch.where(better, i, best_i), torch.where(better, j, best_j)
    rows = torch.arange(b, device=guide.device)[:, None, None]
    return confidence[rows, best_i, best_j], index[rows, best_i, best_j]
