"""Perception: segmenters (ground truth, learned), the segmentation Transform, and the
ground-truth images and training of the learned one (``train.py algo=segmentation``)."""

from mass_rl.perception.images import GroundTruthImages, ImageSetConfig, collect_ground_truth_images
from mass_rl.perception.learned import CheckpointError, LearnedSegmenter
from mass_rl.perception.model import SegmentationNet
from mass_rl.perception.segmenters import GroundTruthSegmenter, Segmentation, Segmenter
from mass_rl.perception.transform import SegmentationTransform

__all__ = [
    "CheckpointError",
    "GroundTruthImages",
    "GroundTruthSegmenter",
    "ImageSetConfig",
    "LearnedSegmenter",
    "Segmentation",
    "SegmentationNet",
    "SegmentationTransform",
    "Segmenter",
    "collect_ground_truth_images",
]
