"""Perception: segmenters (ground truth, later learned), the segmentation Transform and
the ground-truth images a learned segmenter trains on."""

from mass_rl.perception.images import GroundTruthImages, ImageSetConfig, collect_ground_truth_images
from mass_rl.perception.model import SegmentationNet
from mass_rl.perception.segmenters import GroundTruthSegmenter, Segmentation, Segmenter
from mass_rl.perception.transform import SegmentationTransform

__all__ = [
    "GroundTruthImages",
    "GroundTruthSegmenter",
    "ImageSetConfig",
    "Segmentation",
    "SegmentationNet",
    "SegmentationTransform",
    "Segmenter",
    "collect_ground_truth_images",
]
