"""Instance appearance from image features: the paper's feature matching (Appendix H).

The paper back-projects a spatial feature map of an ImageNet ResNet-50 (256
channels after its first residual block) into the voxel grid and matches
instances on their mean voxel feature instead of their mean colour. No
pretrained network can be downloaded here, so the features come from the
shipped segmenter's encoder (:class:`SegmenterFeatures`: its activations at
1/8 resolution, 64 channels for ``checkpoints/segmenter.pt``), which was
trained on this simulator's images.

The map's voxels store colour, not 64 more channels: that would multiply the
map's memory and its per-frame update. :class:`FeatureMemory` keeps each
phase's frames instead, coarsely (float16 features at 1/8 resolution, float16
depth, the camera), and :class:`FeatureDistance` computes an instance's feature
only when the maps are compared, once per episode: each of the instance's
voxels takes the mean feature of the frames in which it was the surface seen
(its projected depth within ``depth_tolerance`` of the frame's depth there), and
the instance the mean over its voxels that were seen. That is the paper's
mean voxel feature, computed late.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

from mass_rl.mapping import VoxelGrid
from mass_rl.mapping.projection import project_points
from mass_rl.perception.learned import load_checkpoint
from mass_rl.perception.model import InferenceNet, pixel_heights
from mass_rl.rearrange.instances import Instance

__all__ = ["FeatureDistance", "FeatureMemory", "SegmenterFeatures"]

#: The encoder stages whose output is the feature map: the stem (1/2) and two downsamplings.
_DOWN_STAGES = 2
FEATURE_STRIDE = 2 ** (1 + _DOWN_STAGES)


class SegmenterFeatures:
    """A segmentation checkpoint's encoder as a feature extractor: ``(C, H / 8, W / 8)`` a frame.

    Args:
        checkpoint: keyword-only; a file written by ``train.py algo=segmentation``.

    Raises:
        CheckpointError: for a file that is not a segmentation checkpoint.

    Examples:
        >>> encoder = SegmenterFeatures(checkpoint="checkpoints/segmenter.pt")
        >>> rgb = torch.zeros(64, 64, 3, dtype=torch.uint8)
        >>> k = torch.tensor([[32.0, 0, 31.5], [0, 32, 31.5], [0, 0, 1]])
        >>> pose = torch.tensor([0.0, 0, 1.5, 0, 0])
        >>> encoder(rgb, torch.ones(64, 64), k, pose).shape
        torch.Size([64, 8, 8])
    """

    stride = FEATURE_STRIDE

    def __init__(self, *, checkpoint: Path | str):
        net, _ = load_checkpoint(checkpoint)
        self.channels = net.widths[_DOWN_STAGES]
        self.net = InferenceNet(net)  # the segmenter's fast inference path

    @torch.inference_mode()
    def __call__(
        self, rgb: torch.Tensor, depth: torch.Tensor, intrinsics: torch.Tensor, pose: torch.Tensor
    ) -> torch.Tensor:
        """One frame's features: uint8 ``(H, W, 3)`` RGB, depth, ``K`` and pose in."""
        depth = depth[None].to(torch.float32)
        height = pixel_heights(depth, intrinsics[None].to(torch.float32), pose[None])
        x = self.net.prepare(rgb[None], depth, height)
        return self.net.encode(x, stages=_DOWN_STAGES)[-1][0].contiguous()


class _Frame(NamedTuple):
    features: torch.Tensor  # float16 (C, h, w)
    depth: torch.Tensor  # float16 (H, W)
    intrinsics: torch.Tensor
    pose: torch.Tensor


class FeatureMemory:
    """Each phase's frames, kept for instance features (see the module docstring).

    Args:
        encoder: keyword-only; the feature extractor (a :class:`SegmenterFeatures`).
        depth_tolerance: keyword-only; how far, in metres, a voxel's projected depth
            may be from the frame's depth at its pixel for the frame to have seen it
            (default 0.15: three 5 cm voxels).

    Examples:
        >>> memory = FeatureMemory(encoder=SegmenterFeatures(checkpoint="checkpoints/segmenter.pt"))
        >>> memory.clear()
        >>> memory.frames(0)
        0
    """

    def __init__(self, *, encoder: SegmenterFeatures, depth_tolerance: float = 0.15):
        if not (np.isfinite(depth_tolerance) and depth_tolerance > 0):
            raise ValueError(f"depth_tolerance must be metres > 0, got {depth_tolerance!r}")
        self.encoder = encoder
        self.depth_tolerance = float(depth_tolerance)
        self._frames: tuple[list[_Frame], list[_Frame]] = ([], [])

    def clear(self) -> None:
        """Forget both phases' frames (a new episode)."""
        self._frames = ([], [])

    def frames(self, phase: int) -> int:
        """How many frames a phase holds."""
        return len(self._frames[phase])

    def add(self, obs: Mapping) -> None:
        """Keep one observation's features, depth and camera under its phase.

        Args:
            obs: an observation with ``rgb``, ``depth``, ``intrinsics``, ``pose``
                and ``phase`` (the simulator's or the torchrl env's).
        """
        rgb, depth, k, pose = (
            torch.as_tensor(np.asarray(obs[key])) for key in ("rgb", "depth", "intrinsics", "pose")
        )
        phase = int(np.asarray(obs["phase"]).reshape(()))
        features = self.encoder(rgb, depth, k, pose)
        frame = _Frame(features.to(torch.float16), depth.to(torch.float16), k.float(), pose.float())
        self._frames[phase].append(frame)

    def instance_features(
        self, phase: int, instances: Sequence[Instance], grid: VoxelGrid
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Each instance's mean voxel feature over the phase's frames.

        Args:
            phase: 0 (walkthrough) or 1 (unshuffle).
            instances: the instances of that phase's map.
            grid: the map's voxel grid.

        Returns:
            float32 ``(n, C)`` features and bool ``(n,)``: whether any of the
            instance's voxels was seen in a kept frame (its feature is 0 if not).
        """
        channels = self.encoder.channels
        if not instances:
            return torch.zeros(0, channels), torch.zeros(0, dtype=torch.bool)
        voxels = torch.from_numpy(np.concatenate([i.voxels for i in instances]))
        owner = torch.repeat_interleave(torch.tensor([i.num_voxels for i in instances]))
        centres = grid.index_to_world(voxels).to(torch.float32)
        sums, counts = torch.zeros(len(voxels), channels), torch.zeros(len(voxels))
        for frame in self._frames[phase]:
            seen, features = self._seen_features(frame, centres)
            sums.index_add_(0, seen, features)
            counts.index_add_(0, seen, torch.ones(len(seen)))
        voxel_seen = counts > 0
        means = sums[voxel_seen] / counts[voxel_seen, None]
        owners = owner[voxel_seen]
        totals = torch.zeros(len(instances), channels).index_add_(0, owners, means)
        per_instance = torch.bincount(owners, minlength=len(instances)).to(torch.float32)
        seen_any = per_instance > 0
        return totals / per_instance.clamp(min=1)[:, None], seen_any

    def _seen_features(
        self, frame: _Frame, centres: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Which voxel centres a frame saw as its surface, and their features there."""
        height, width = frame.depth.shape
        uvz = project_points(centres, frame.intrinsics, frame.pose)
        u, v, z = uvz[:, 0].round().long(), uvz[:, 1].round().long(), uvz[:, 2]
        inside = (z > 0) & (u >= 0) & (u < width) & (v >= 0) & (v < height)
        rows = inside.nonzero().squeeze(1)
        surface = frame.depth[v[rows], u[rows]].to(torch.float32)
        rows = rows[(surface - z[rows]).abs() <= self.depth_tolerance]
        stride = self.encoder.stride
        _, fh, fw = frame.features.shape
        fu = (u[rows] // stride).clamp(max=fw - 1)
        fv = (v[rows] // stride).clamp(max=fh - 1)
        return rows, frame.features[:, fv, fu].T.to(torch.float32)


class FeatureDistance:
    """Cosine distance between instances' mean voxel features: an :class:`AppearanceCost`.

    The encoder's features follow ReLUs, so they are non-negative and the distance
    lies in [0, 1]. An instance with no feature (none of its voxels seen in a kept
    frame) is at distance 1 from everything.

    Args:
        memory: the :class:`FeatureMemory` the agent fills as it maps.
        grid: keyword-only; the maps' voxel grid (default ``VoxelGrid()``, the maps').

    Examples:
        >>> from mass_rl.rearrange import InstanceMatcher
        >>> memory = FeatureMemory(encoder=SegmenterFeatures(checkpoint="checkpoints/segmenter.pt"))
        >>> matcher = InstanceMatcher(cost=FeatureDistance(memory))
    """

    def __init__(self, memory: FeatureMemory, *, grid: VoxelGrid | None = None):
        self.memory = memory
        self.grid = VoxelGrid() if grid is None else grid

    def __call__(
        self, walkthrough: Sequence[Instance], unshuffle: Sequence[Instance]
    ) -> np.ndarray:
        """The ``(len(walkthrough), len(unshuffle))`` cost matrix."""
        a, a_seen = self.memory.instance_features(0, walkthrough, self.grid)
        b, b_seen = self.memory.instance_features(1, unshuffle, self.grid)
        a = torch.nn.functional.normalize(a, dim=1)
        b = torch.nn.functional.normalize(b, dim=1)
        cost = (1.0 - a @ b.T).clamp(0.0, 1.0)
        cost[~a_seen] = 1.0
        cost[:, ~b_seen] = 1.0
        return cost.double().numpy()
