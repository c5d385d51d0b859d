"""Free-space test: which voxels lie on camera rays before the surface the rays hit.

A voxel is seen through when every corner of its cube projects into the
image in front of the observed surface: the surface depth at the corner's
pixel position (bilinear between the four nearest pixels) exceeds the
corner's planar depth by more than ``margin``. Testing the corners, not
just the centre, keeps a voxel that holds a sliver of surface (an object's
silhouette edge, a floor seen at a grazing angle) while still clearing the
thin layer just above a floor where a moved object stood. Bilinear
sampling makes planar surfaces exact between pixels, and any unusable
depth among the four pixels (0, NaN, inf, beyond ``max_range``) or a
position off the image makes the answer "not seen through", so holes and
borders never carve.

Visiting each stored voxel once (O(N) per frame; corners only for the few
voxels whose centre passes) replaces marching every ray through the grid,
and is exact on the voxels that matter: a voxel not in the map has no mass
to decay.
"""

from __future__ import annotations

import itertools

import torch
import torch.nn.functional as F

from mass_rl.mapping.projection import _valid_depth, project_points

__all__ = ["in_front_of_surface", "surface_depth_at"]

_CORNERS = torch.tensor(list(itertools.product((-0.5, 0.5), repeat=3)))  # unit cube, (8, 3)


def surface_depth_at(
    depth: torch.Tensor, u: torch.Tensor, v: torch.Tensor, *, max_range: float
) -> torch.Tensor:
    """Bilinear surface depth at pixel positions ``(u, v)``, NaN where any neighbour is unusable.

    Args:
        depth: ``(H, W)`` planar depth, metres.
        u: ``(N,)`` column positions (pixel centres at integers).
        v: ``(N,)`` row positions.
        max_range: depth beyond this is unusable.

    Returns:
        float32 ``(N,)``.

    Examples:
        >>> depth = torch.tensor([[1.0, 3.0], [1.0, 0.0]])
        >>> surface_depth_at(depth, torch.tensor([0.5, 0.5]), torch.tensor([0.0, 1.0]),
        ...                  max_range=10.0).tolist()
        [2.0, nan]
    """
    h, w = depth.shape
    valid = _valid_depth(depth, max_range)
    planes = torch.stack([torch.where(valid, depth, 0.0), valid.to(depth.dtype)])[None]
    # align_corners=True maps pixel centres 0 and W - 1 to -1 and 1; outside is padded with 0.
    grid = torch.stack([u / max(w - 1, 1) * 2 - 1, v / max(h - 1, 1) * 2 - 1], -1)
    sampled = F.grid_sample(planes, grid.view(1, 1, -1, 2), align_corners=True)[0, :, 0]
    surface, weight = sampled[0], sampled[1]
    return torch.where(weight > 1 - 1e-4, surface, torch.nan)


def _seen_through(
    points: torch.Tensor,
    depth: torch.Tensor,
    intrinsics: torch.Tensor,
    pose: torch.Tensor,
    margin: float,
    max_range: float,
) -> torch.Tensor:
    u, v, z = project_points(points, intrinsics, pose).unbind(1)
    surface = surface_depth_at(depth, u.nan_to_num(), v.nan_to_num(), max_range=max_range)
    # NaN (unknown surface, or z = 0) fails the comparison: unknown is never free.
    return (z > 0) & (z <= max_range) & (z + margin < surface)


def in_front_of_surface(
    centers: torch.Tensor,
    voxel_size: float,
    depth: torch.Tensor,
    intrinsics: torch.Tensor,
    pose: torch.Tensor,
    *,
    margin: float,
    max_range: float,
) -> torch.Tensor:
    """Whether each voxel cube lies entirely in front of the observed surface.

    Args:
        centers: ``(N, 3)`` world coordinates of voxel centres.
        voxel_size: the cube's edge, metres.
        depth: ``(H, W)`` planar depth, metres.
        intrinsics: the 3x3 ``K``.
        pose: ``(5,)`` camera pose ``(x, y, z, yaw, pitch)``.
        margin: each corner must lie more than this in front of the surface (metres).
        max_range: corners and surfaces farther than this are not used.

    Returns:
        bool ``(N,)``.

    Examples:
        >>> k = torch.tensor([[2.0, 0, 1.5], [0, 2, 1.5], [0, 0, 1]])
        >>> pose = torch.tensor([0.0, 0, 1, 0, 0])  # looking along +x at a wall 3 m away
        >>> centers = torch.tensor([[1.0, 0, 1], [2.97, 0, 1], [-1.0, 0, 1]])
        >>> in_front_of_surface(centers, 0.05, torch.full((4, 4), 3.0), k, pose, margin=0.02,
        ...                     max_range=10.0).tolist()
        [True, False, False]
    """
    free = _seen_through(centers, depth, intrinsics, pose, 0.0, max_range)
    candidates = free.nonzero().squeeze(1)
    if not len(candidates):
        return free
    offsets = _CORNERS.to(centers.device) * voxel_size
    corners = (centers[candidates, None, :] + offsets).reshape(-1, 3)
    inside = _seen_through(corners, depth, intrinsics, pose, margin, max_range)
    free[candidates] = inside.view(-1, 8).all(1)
    return free
