"""Segmentation quality: per-class IoU from a confusion matrix, and kept-pixel precision/recall."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from envs.classes import CLASS_INDEX, CLASSES, PICKUPABLE_TYPES

__all__ = ["ConfusionMatrix", "threshold_sweep"]


class ConfusionMatrix:
    """Counts of (true class, predicted class) pixels, accumulated over batches.

    Args:
        num_classes: keyword-only; C.

    Examples:
        >>> cm = ConfusionMatrix(num_classes=3)
        >>> cm.add(torch.tensor([0, 1, 1, 2]), torch.tensor([0, 1, 2, 2]))
        >>> [round(v, 2) for v in cm.iou().tolist()]
        [1.0, 0.5, 0.5]
    """

    def __init__(self, *, num_classes: int = len(CLASSES)):
        self.num_classes = num_classes
        self.counts = torch.zeros(num_classes, num_classes, dtype=torch.int64)

    def add(self, label: torch.Tensor, prediction: torch.Tensor) -> None:
        """Count pixels; ``label`` and ``prediction`` hold class indices of the same shape."""
        c = self.num_classes
        pairs = label.reshape(-1).to(torch.int64) * c + prediction.reshape(-1).to(torch.int64)
        self.counts += torch.bincount(pairs, minlength=c * c).reshape(c, c)

    def iou(self) -> torch.Tensor:
        """float64 ``(C,)`` IoU per class; NaN where a class is neither present nor predicted."""
        counts = self.counts.double()
        hit = counts.diagonal()
        union = counts.sum(0) + counts.sum(1) - hit
        return torch.where(union > 0, hit / union.clamp(min=1), torch.nan)

    def summary(self) -> dict[str, float]:
        """``miou_all`` (classes present), ``miou_pickupable`` and ``pixel_accuracy``.

        mIoU averages the classes that appear in the labels or predictions;
        ``miou_pickupable`` does so over the pickupable classes of ``envs.CLASSES``.
        """
        iou = self.iou()
        pickupable = torch.tensor([CLASS_INDEX[t] for t in PICKUPABLE_TYPES])
        pickupable = pickupable[pickupable < self.num_classes]  # all of them for envs.CLASSES
        return {
            "miou_all": float(iou.nanmean()),
            "miou_pickupable": float(iou[pickupable].nanmean()) if len(pickupable) else math.nan,
            "pixel_accuracy": float(self.counts.diagonal().sum() / self.counts.sum().clamp(min=1)),
        }

    def per_class(self) -> dict[str, float | None]:
        """IoU by class name (None where the class never appeared)."""
        return {CLASSES[k]: None if torch.isnan(v) else float(v) for k, v in enumerate(self.iou())}


def threshold_sweep(
    label: torch.Tensor,
    prediction: torch.Tensor,
    confidence: torch.Tensor,
    thresholds: Sequence[float] = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95),
) -> list[dict[str, float]]:
    """Precision and recall of the pixels a detection threshold keeps.

    A kept pixel (confidence >= threshold) is correct when its class is the
    label; recall is the share of all pixels that are kept and correct.

    Returns:
        One ``{"threshold", "kept", "precision", "recall"}`` per threshold.
    """
    correct = prediction == label
    out = []
    for t in thresholds:
        kept = confidence >= t
        n_kept = int(kept.sum())
        out.append(
            {
                "threshold": float(t),
                "kept": n_kept / max(label.numel(), 1),
                "precision": float((correct & kept).sum()) / max(n_kept, 1),
                "recall": float((correct & kept).sum()) / max(label.numel(), 1),
            }
        )
    return out
