"""The voxel grid: bounds, voxel size and the world <-> voxel index arithmetic.

World frame (docs/design.md): z up, metres, relative to the episode start. A voxel
``(i, j, k)`` covers ``lower + [i, i + 1) * voxel_size`` along x (likewise y,
z); its linear key is ``(i * ny + j) * nz + k`` (C order), so sorting keys
sorts voxels by x, then y, then z.

The default grid covers x, y in [-8, 8) and z in [-0.125, 3.075) at 0.05 m:
320 x 320 x 64 voxels. The z range is shifted by half a voxel from
[-0.1, 3.1) so that the floor plane z = 0 lies on a voxel *centre*: a floor
seen in float32 then fills one voxel layer, instead of jittering across the
boundary between two layers (which would double the floor voxels and push
the first free layer of a height band up by a voxel).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch

__all__ = ["VoxelGrid"]

_INT32_MAX = 2**31 - 1


@dataclass(frozen=True)
class VoxelGrid:
    """An axis-aligned box of cubic voxels in the world frame.

    Args:
        lower: world coordinates ``(x, y, z)`` of the grid's lower corner, metres.
        voxel_size: edge length of one voxel, metres.
        shape: voxels along x, y and z.

    Raises:
        ValueError: for a non-positive or non-finite voxel size, a shape that
            is not three positive integers, or a non-finite corner.

    Examples:
        >>> grid = VoxelGrid()
        >>> grid.shape, grid.upper
        ((320, 320, 64), (8.0, 8.0, 3.075))
        >>> grid.world_to_index(torch.tensor([[0.01, -0.01, 0.0]])).tolist()
        [[160, 159, 2]]
    """

    lower: tuple[float, float, float] = (-8.0, -8.0, -0.125)
    voxel_size: float = 0.05
    shape: tuple[int, int, int] = (320, 320, 64)

    def __post_init__(self) -> None:
        lower = tuple(float(v) for v in self.lower)
        shape = tuple(self.shape)
        if len(lower) != 3 or not all(math.isfinite(v) for v in lower):
            raise ValueError(f"lower must be 3 finite numbers (x, y, z), got {self.lower!r}")
        if len(shape) != 3 or not all(isinstance(n, int) and n > 0 for n in shape):
            raise ValueError(f"shape must be 3 positive ints (nx, ny, nz), got {self.shape!r}")
        size = float(self.voxel_size)
        if not (math.isfinite(size) and size > 0):
            raise ValueError(f"voxel_size must be a positive number of metres, got {size!r}")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "voxel_size", size)

    @classmethod
    def from_bounds(
        cls, lower: Sequence[float], upper: Sequence[float], *, voxel_size: float = 0.05
    ) -> VoxelGrid:
        """A grid spanning ``[lower, upper)``; each extent must be a whole number of voxels.

        Args:
            lower: lower corner ``(x, y, z)``, metres.
            upper: upper corner ``(x, y, z)``, metres, above ``lower`` on every axis.
            voxel_size: voxel edge, metres.

        Returns:
            The grid.

        Raises:
            ValueError: if an extent is not positive or not a multiple of
                ``voxel_size`` (to 1e-6 of a voxel).

        Examples:
            >>> VoxelGrid.from_bounds((-1, -1, 0), (1, 1, 0.5), voxel_size=0.1).shape
            (20, 20, 5)
        """
        if len(lower) != 3 or len(upper) != 3:
            raise ValueError(f"lower and upper must be (x, y, z), got {lower!r}, {upper!r}")
        counts = [
            (float(b) - float(a)) / float(voxel_size) for a, b in zip(lower, upper, strict=True)
        ]
        shape = tuple(round(n) for n in counts)
        if any(n <= 0 or abs(n - round(n)) > 1e-6 for n in counts):
            raise ValueError(
                f"upper - lower must be a positive multiple of voxel_size={voxel_size} on every"
                f" axis, got lower={tuple(lower)}, upper={tuple(upper)}"
            )
        return cls(tuple(float(v) for v in lower), float(voxel_size), shape)

    @property
    def upper(self) -> tuple[float, float, float]:
        """The upper (exclusive) corner, metres."""
        return tuple(
            round(a + n * self.voxel_size, 9) for a, n in zip(self.lower, self.shape, strict=True)
        )

    @property
    def num_cells(self) -> int:
        """Voxels in the whole grid, ``nx * ny * nz``."""
        nx, ny, nz = self.shape
        return nx * ny * nz

    @property
    def key_dtype(self) -> torch.dtype:
        """The smallest integer dtype that holds every linear key (int32 if it fits)."""
        return torch.int32 if self.num_cells <= _INT32_MAX else torch.int64

    def _axis(self, values: Sequence[float], like: torch.Tensor, dim: int) -> torch.Tensor:
        """``values`` as a tensor that broadcasts along the coordinate axis ``dim`` of ``like``."""
        shape = [1] * like.dim()
        shape[dim] = 3
        return torch.tensor(values, dtype=like.dtype, device=like.device).view(shape)

    def world_to_index(
        self, points: torch.Tensor, *, dim: int = -1, dtype: torch.dtype = torch.int64
    ) -> torch.Tensor:
        """Voxel indices ``(i, j, k)`` of world points (not clipped; see :meth:`contains_index`).

        Args:
            points: float tensor whose axis ``dim`` holds ``(x, y, z)``.
            dim: the coordinate axis (``-1`` for ``(N, 3)``, ``0`` for ``(3, N)``).
            dtype: integer dtype of the result (int32 is faster where it fits).

        Returns:
            ``floor((points - lower) / voxel_size)`` as ``dtype``, same shape as ``points``
            (computed as ``floor(points / voxel_size - lower / voxel_size)``).

        Examples:
            >>> VoxelGrid().world_to_index(torch.tensor([-8.0, 7.99, 0.03])).tolist()
            [0, 319, 3]
        """
        return self.cell_coordinates(points, dim=dim).to(dtype)

    def cell_coordinates(
        self, points: torch.Tensor, *, dim: int = -1, out: torch.Tensor | None = None
    ) -> torch.Tensor:
        """:meth:`world_to_index` before the cast: integer-valued floats, ``points``' dtype.

        Every voxel lookup goes through this one formula, so that all of them
        (the map's fused key path included) agree to the bit.

        Args:
            points: float tensor whose axis ``dim`` holds ``(x, y, z)``.
            dim: the coordinate axis.
            out: write the result here (may be ``points`` itself).

        Returns:
            ``floor(points / voxel_size - lower / voxel_size)``, same shape as ``points``.

        Examples:
            >>> VoxelGrid().cell_coordinates(torch.tensor([-8.0, 7.99, 0.03])).tolist()
            [0.0, 319.0, 3.0]
        """
        scale, offset = self.cell_transform()
        # Two float32 roundings, a product then a sum (never a fused multiply-add), so
        # that the compiled key kernel (mass_rl.mapping.kernels) computes the same cells.
        cells = torch.mul(points, self._axis([scale] * 3, points, dim), out=out)
        return cells.add_(self._axis(offset, points, dim)).floor_()

    def cell_transform(self) -> tuple[float, tuple[float, float, float]]:
        """``(scale, offset)`` of :meth:`cell_coordinates`: ``floor(p * scale + offset)``.

        Returns:
            ``1 / voxel_size`` and ``-lower / voxel_size``, to be rounded to the points'
            dtype before use.

        Examples:
            >>> VoxelGrid().cell_transform()
            (20.0, (160.0, 160.0, 2.5))
        """
        scale = 1.0 / self.voxel_size
        return scale, tuple(-v * scale for v in self.lower)

    def index_to_world(self, index: torch.Tensor, *, dim: int = -1) -> torch.Tensor:
        """World coordinates of voxel centres.

        Args:
            index: integer tensor whose axis ``dim`` holds ``(i, j, k)``.
            dim: the coordinate axis.

        Returns:
            float32 ``lower + (index + 0.5) * voxel_size``, same shape as ``index``.

        Examples:
            >>> VoxelGrid().index_to_world(torch.tensor([160, 160, 2])).tolist()
            [0.02500000037252903, 0.02500000037252903, 0.0]
        """
        # float64 inside: in float32, -8 + 160.5 * 0.05 is off by 6e-7.
        index = index.to(torch.float64)
        lower = self._axis(self.lower, index, dim)
        return (lower + (index + 0.5) * self.voxel_size).to(torch.float32)

    def contains_index(self, index: torch.Tensor, *, dim: int = -1) -> torch.Tensor:
        """Whether voxel indices lie inside the grid.

        Args:
            index: integer tensor whose axis ``dim`` holds ``(i, j, k)``.
            dim: the coordinate axis.

        Returns:
            bool tensor, ``index`` without the axis ``dim``.

        Examples:
            >>> VoxelGrid().contains_index(torch.tensor([[0, 0, 0], [320, 0, 0]])).tolist()
            [True, False]
        """
        last = self._axis([n - 1 for n in self.shape], index, dim)
        # Sign bits: i | (n - 1 - i) is negative iff i < 0 or i > n - 1; 3x faster than
        # comparing against both bounds and reducing over the axis.
        i, j, k = (index | (last - index)).unbind(dim)
        return (i | j | k) >= 0

    def contains(self, points: torch.Tensor, *, dim: int = -1) -> torch.Tensor:
        """Whether world points lie inside ``[lower, upper)`` (NaN and inf are outside).

        Args:
            points: float tensor whose axis ``dim`` holds ``(x, y, z)``.
            dim: the coordinate axis.

        Returns:
            bool tensor, ``points`` without the axis ``dim``; consistent with
            :meth:`world_to_index` (a point is inside iff its voxel is).

        Examples:
            >>> VoxelGrid().contains(torch.tensor([[0.0, 0.0, 3.1], [0.0, 0.0, 3.0]])).tolist()
            [False, True]
        """
        finite = torch.isfinite(points).all(dim)
        # NaN would turn into an arbitrary integer: test it on the clean copy.
        clean = torch.where(finite.unsqueeze(dim), points, torch.zeros_like(points))
        return finite & self.contains_index(self.world_to_index(clean, dim=dim), dim=dim)

    def ravel(self, index: torch.Tensor, *, dim: int = -1) -> torch.Tensor:
        """Linear keys ``(i * ny + j) * nz + k`` of in-grid voxel indices.

        Args:
            index: integer tensor whose axis ``dim`` holds ``(i, j, k)``; its
                dtype is kept (int32 only where :attr:`key_dtype` is int32).
            dim: the coordinate axis.

        Returns:
            keys, ``index`` without the axis ``dim``.

        Examples:
            >>> VoxelGrid().ravel(torch.tensor([1, 2, 3])).item()
            20611
        """
        _, ny, nz = self.shape
        i, j, k = index.unbind(dim)
        return (i * ny + j) * nz + k

    def unravel(self, keys: torch.Tensor, *, dim: int = -1) -> torch.Tensor:
        """Voxel indices ``(i, j, k)`` of linear keys (inverse of :meth:`ravel`).

        Args:
            keys: integer tensor of linear keys.
            dim: where to insert the coordinate axis in the result.

        Returns:
            int64 indices, ``keys.shape`` with a size-3 axis at ``dim``.

        Examples:
            >>> VoxelGrid().unravel(torch.tensor([20611])).tolist()
            [[1, 2, 3]]
        """
        _, ny, nz = self.shape
        keys = keys.to(torch.int64)
        return torch.stack([keys // (ny * nz), keys // nz % ny, keys % nz], dim)
