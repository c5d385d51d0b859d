"""Segmentation as a torchrl observation ``Transform``."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Bounded, Composite
from torchrl.envs.transforms import Transform

from mass_rl.perception.segmenters import Segmenter

__all__ = ["SegmentationTransform"]


class SegmentationTransform(Transform):
    """Run a :class:`~mass_rl.perception.Segmenter` on every observation, reset included.

    Writes the per-pixel class index and confidence under ``class_index_key``
    and ``confidence_key``: the keys :class:`~mass_rl.transforms.SemanticMapTransform`
    reads by default. Inference runs under ``torch.inference_mode``; any batch works.

    Args:
        segmenter: the segmenter; its ``in_keys`` say what it reads.
        class_index_key: keyword-only; where the class index goes.
        confidence_key: keyword-only; where the confidence goes.

    Examples:
        >>> from torchrl.envs import TransformedEnv
        >>> from envs import RearrangeEnv
        >>> from mass_rl.perception import GroundTruthSegmenter
        >>> env = TransformedEnv(RearrangeEnv(width=32, height=32, privileged=True),
        ...                      SegmentationTransform(GroundTruthSegmenter()))
        >>> env.reset()["class_index"].shape
        torch.Size([32, 32])
    """

    def __init__(
        self,
        segmenter: Segmenter,
        *,
        class_index_key: NestedKey = "class_index",
        confidence_key: NestedKey = "class_confidence",
    ):
        if not isinstance(segmenter, Segmenter):
            raise TypeError(f"segmenter must be a Segmenter, got {type(segmenter).__name__}")
        super().__init__(
            in_keys=list(segmenter.in_keys), out_keys=[class_index_key, confidence_key]
        )
        self.segmenter = segmenter

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        inputs = [next_tensordict.get(key) for key in self.in_keys]
        with torch.inference_mode():
            seg = self.segmenter(*inputs)
        next_tensordict.set(self.out_keys[0], seg.class_index.clone())
        next_tensordict.set(self.out_keys[1], seg.confidence.clone())
        return next_tensordict

    def _reset(
        self, tensordict: TensorDictBase | None, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        batch = observation_spec.shape
        first = observation_spec[self.in_keys[0]].shape
        pixels = (*batch, *first[len(batch) : len(batch) + 2])  # (..., H, W) of the input image
        last = self.segmenter.num_classes - 1
        observation_spec[self.out_keys[0]] = Bounded(-1, last, pixels, dtype=torch.int64)
        observation_spec[self.out_keys[1]] = Bounded(0.0, 1.0, pixels, dtype=torch.float32)
        return observation_spec
