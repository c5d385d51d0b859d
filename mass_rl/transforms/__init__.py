"""torchrl transforms of the method: the semantic voxel map as an observation."""

from mass_rl.transforms.semantic_map import (
    COMPACT_TOP_DOWN_CLASSES,
    PHASE_NAMES,
    PIXEL_CENTERS,
    TOP_DOWN_DTYPES,
    SemanticMapTransform,
    ground_truth_map_transform,
)

__all__ = [
    "COMPACT_TOP_DOWN_CLASSES",
    "PHASE_NAMES",
    "PIXEL_CENTERS",
    "TOP_DOWN_DTYPES",
    "SemanticMapTransform",
    "ground_truth_map_transform",
]
