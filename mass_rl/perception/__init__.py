"""Perception: segmenters (ground truth, later learned) and the segmentation Transform."""

from mass_rl.perception.segmenters import GroundTruthSegmenter, Segmentation, Segmenter
from mass_rl.perception.transform import SegmentationTransform

__all__ = ["GroundTruthSegmenter", "Segmentation", "SegmentationTransform", "Segmenter"]
