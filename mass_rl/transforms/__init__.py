"""torchrl transforms of the method: the semantic voxel map as an observation."""

from mass_rl.transforms.semantic_map import (
    PHASE_NAMES,
    SemanticMapTransform,
    ground_truth_map_transform,
)

__all__ = ["PHASE_NAMES", "SemanticMapTransform", "ground_truth_map_transform"]
