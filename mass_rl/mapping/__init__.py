"""Voxel semantic mapping: the grid, depth back-projection and the sparse semantic map.

Examples:
    >>> import torch
    >>> from mass_rl.mapping import SemanticVoxelMap, VoxelGrid
    >>> vmap = SemanticVoxelMap(grid=VoxelGrid(), num_classes=66)
    >>> k = torch.tensor([[32.0, 0, 31.5], [0, 32, 31.5], [0, 0, 1]])
    >>> pose = torch.tensor([0.0, 0.0, 1.5, 0.0, 0.5])  # 1.5 m high, pitched down
    >>> seen = vmap.update(torch.full((64, 64), 2.0), k, pose,
    ...                    class_index=torch.zeros(64, 64, dtype=torch.int64))
    >>> seen == vmap.num_voxels > 0
    True
    >>> vmap.top_down(cell_size=0.25).shape, vmap.obstacles(cell_size=0.25).shape
    (torch.Size([66, 64, 64]), torch.Size([64, 64]))
"""

from __future__ import annotations

from mass_rl.mapping.carving import in_front_of_surface, surface_depth_at
from mass_rl.mapping.frame import FrameVoxels, PixelLabels, group_pixels, pixel_labels
from mass_rl.mapping.grid import VoxelGrid
from mass_rl.mapping.projection import (
    BackProjection,
    backproject_depth,
    camera_rotation,
    pixel_rays,
    project_points,
    world_points,
)
from mass_rl.mapping.storage import SparseRows
from mass_rl.mapping.voxel_map import SemanticVoxelMap

__all__ = [
    "BackProjection",
    "FrameVoxels",
    "PixelLabels",
    "SemanticVoxelMap",
    "SparseRows",
    "VoxelGrid",
    "backproject_depth",
    "camera_rotation",
    "group_pixels",
    "in_front_of_surface",
    "pixel_labels",
    "pixel_rays",
    "project_points",
    "surface_depth_at",
    "world_points",
]
