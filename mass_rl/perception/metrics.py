"""Segmentation quality: per-class IoU from a confusion matrix, and kept-pixel precision/recall."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from envs.classes import CLASS_INDEX, CLASSES, PICKUPABLE_TYPES

__all__ = ["ConfusionMatrix", "ThresholdSweep"]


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


class ThresholdSweep:
    """Precision and recall of the pixels each detection threshold keeps, accumulated over batches.

    A kept pixel (confidence >= threshold) is correct when its class is the
    label; recall is the share of all pixels that are kept and correct.

    Args:
        thresholds: keyword-only; the thresholds swept.

    Examples:
        >>> sweep = ThresholdSweep(thresholds=(0.9,))
        >>> sweep.add(torch.tensor([0, 1]), torch.tensor([0, 2]), torch.tensor([0.95, 0.99]))
        >>> sweep.result()[0]["precision"], sweep.result()[0]["recall"]
        (0.5, 0.5)
    """

    def __init__(self, *, thresholds: Sequence[float] = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95)):
        self.thresholds = tuple(float(t) for t in thresholds)
        self._cut = torch.tensor(self.thresholds)
        self.kept = torch.zeros(len(self.thresholds), dtype=torch.int64)
        self.correct = torch.zeros(len(self.thresholds), dtype=torch.int64)
        self.pixels = 0

    def add(self, label: torch.Tensor, prediction: torch.Tensor, confidence: torch.Tensor) -> None:
        """Count one batch of pixels (any shape, the same for the three)."""
        correct = (prediction == label).reshape(-1)
        kept = confidence.reshape(-1, 1) >= self._cut  # (pixels, thresholds)
        self.kept += kept.sum(0)
        self.correct += (kept & correct[:, None]).sum(0)
        self.pixels += label.numel()

    def result(self) -> list[dict[str, float]]:
        """One ``{"threshold", "kept", "precision", "recall"}`` per threshold."""
        total = max(self.pixels, 1)
        return [
            {
                "threshold": t,
                "kept": int(k) / total,
                "precision": int(c) / max(int(k), 1),
                "recall": int(c) / total,
            }
            for t, k, c in zip(self.thresholds, self.kept, self.correct, strict=True)
        ]
