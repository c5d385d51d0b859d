"""Segmenters: per-pixel classes of ``envs.CLASSES``, as class index plus confidence.

One interface, :class:`Segmenter`: it names the observation entries it reads
(``in_keys``) and maps them to a :class:`Segmentation`. The ground-truth one
reads the simulator's privileged segmentation (the "GT Segmentation"
ablation); a learned one reads ``rgb`` (and ``depth`` if its model uses it).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

import torch
from tensordict.utils import NestedKey

from envs.classes import CLASSES

__all__ = ["GroundTruthSegmenter", "Segmentation", "Segmenter"]


class Segmentation(NamedTuple):
    """Per-pixel classes.

    Attributes:
        class_index: int64 ``(..., H, W)`` class per pixel, -1 where nothing was detected.
        confidence: float32 ``(..., H, W)`` probability of that class.
    """

    class_index: torch.Tensor
    confidence: torch.Tensor


class Segmenter(ABC):
    """Maps observation entries to a :class:`Segmentation` over ``num_classes`` classes.

    Subclasses set ``in_keys`` (the entries :meth:`__call__` takes, in order)
    and ``num_classes``, and implement :meth:`__call__` for any leading batch
    dimensions.
    """

    in_keys: tuple[NestedKey, ...]
    num_classes: int = len(CLASSES)

    @abstractmethod
    def __call__(self, *inputs: torch.Tensor) -> Segmentation:
        """Segment one batch: ``inputs`` follow ``in_keys``."""


class GroundTruthSegmenter(Segmenter):
    """The simulator's own segmentation, one-hot: confidence 1 everywhere (ground truth).

    Args:
        semantic_key: keyword-only; the privileged semantic image (class per pixel).

    Examples:
        >>> seg = GroundTruthSegmenter()(torch.tensor([[0, 5], [5, 7]]))
        >>> seg.class_index.tolist(), seg.confidence.tolist()
        ([[0, 5], [5, 7]], [[1.0, 1.0], [1.0, 1.0]])
    """

    def __init__(self, *, semantic_key: NestedKey = ("privileged", "semantic")):
        self.in_keys = (semantic_key,)

    def __call__(self, semantic: torch.Tensor) -> Segmentation:
        if semantic.is_floating_point() or semantic.dtype == torch.bool:
            raise ValueError(f"the semantic image must hold integer classes, got {semantic.dtype}")
        index = semantic.to(torch.int64)
        return Segmentation(index, torch.ones(index.shape, dtype=torch.float32))
