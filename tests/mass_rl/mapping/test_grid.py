"""VoxelGrid: bounds, world <-> voxel index conversion, linear keys, inside tests."""

from __future__ import annotations

import math

import pytest
import torch

from mass_rl.mapping import VoxelGrid


@pytest.fixture(scope="module")
def grid() -> VoxelGrid:
    return VoxelGrid()


def _random_points(grid: VoxelGrid, n: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    lower, upper = torch.tensor(grid.lower), torch.tensor(grid.upper)
    return lower + torch.rand(n, 3, generator=g) * (upper - lower) * 0.999


class TestBounds:
    def test_defaults_cover_16_by_16_by_3_2_metres(self, grid):
        assert grid.voxel_size == 0.05
        assert grid.shape == (320, 320, 64)
        assert grid.lower == (-8.0, -8.0, -0.125)
        assert grid.upper == (8.0, 8.0, 3.075)
        assert grid.num_cells == 320 * 320 * 64
        assert grid.key_dtype == torch.int32

    def test_floor_is_a_voxel_centre(self, grid):
        # z = 0 sits mid-voxel, so a float32 floor never straddles two layers.
        k = grid.world_to_index(torch.tensor([[0.0, 0.0, 1e-4], [0.0, 0.0, -1e-4]]))[:, 2]
        assert k.tolist() == [2, 2]
        centre = grid.index_to_world(torch.tensor([0, 0, 2]))
        assert centre[2].item() == pytest.approx(0.0, abs=1e-7)

    def test_from_bounds(self):
        grid = VoxelGrid.from_bounds((-1.0, -2.0, 0.0), (1.0, 2.0, 0.5), voxel_size=0.1)
        assert grid.shape == (20, 40, 5)
        assert grid.upper == pytest.approx((1.0, 2.0, 0.5))

    @pytest.mark.parametrize(
        ("lower", "upper"),
        [((0, 0, 0), (1.03, 1, 1)), ((0, 0, 0), (-1, 1, 1)), ((0, 0), (1, 1, 1))],
    )
    def test_from_bounds_rejects_bad_extents(self, lower, upper):
        with pytest.raises(ValueError, match="voxel_size|lower and upper"):
            VoxelGrid.from_bounds(lower, upper, voxel_size=0.1)

    @pytest.mark.parametrize(
        "kwargs",
        [
            {"voxel_size": 0.0},
            {"voxel_size": -0.05},
            {"voxel_size": math.nan},
            {"shape": (10, 10)},
            {"shape": (10, 0, 10)},
            {"shape": (10.0, 10, 10)},
            {"lower": (0.0, math.inf, 0.0)},
        ],
    )
    def test_rejects_bad_arguments(self, kwargs):
        with pytest.raises(ValueError):
            VoxelGrid(**kwargs)

    def test_huge_grid_uses_int64_keys(self):
        assert VoxelGrid(shape=(2000, 2000, 1000)).key_dtype == torch.int64


class TestConversion:
    def test_known_points(self, grid):
        points = torch.tensor([[-8.0, -8.0, -0.125], [7.999, 7.999, 3.07], [0.01, -0.01, 0.03]])
        assert grid.world_to_index(points).tolist() == [[0, 0, 0], [319, 319, 63], [160, 159, 3]]

    def test_index_to_world_gives_centres(self, grid):
        centres = grid.index_to_world(torch.tensor([[0, 0, 0], [319, 319, 63]]))
        expected = torch.tensor([[-7.975, -7.975, -0.1], [7.975, 7.975, 3.05]])
        torch.testing.assert_close(centres, expected, atol=1e-6, rtol=0)

    def test_point_lies_within_half_a_voxel_of_its_centre(self, grid):
        points = _random_points(grid, 5000)
        centres = grid.index_to_world(grid.world_to_index(points))
        assert (centres - points).abs().max() <= grid.voxel_size / 2 + 1e-5

    def test_centre_maps_back_to_its_index(self, grid):
        g = torch.Generator().manual_seed(1)
        index = torch.stack([torch.randint(0, n, (5000,), generator=g) for n in grid.shape], 1)
        assert torch.equal(grid.world_to_index(grid.index_to_world(index)), index)

    def test_coordinate_axis_first_layout_agrees(self, grid):
        points = _random_points(grid, 100)
        by_row = grid.world_to_index(points)
        by_column = grid.world_to_index(points.T.contiguous(), dim=0, dtype=torch.int32)
        assert torch.equal(by_row, by_column.T.long())
        assert torch.equal(grid.ravel(by_row), grid.ravel(by_column, dim=0).long())

    def test_int32_indices(self, grid):
        index = grid.world_to_index(torch.tensor([[0.0, 0.0, 0.0]]), dtype=torch.int32)
        assert index.dtype == torch.int32


class TestKeys:
    def test_ravel_is_c_order(self, grid):
        _, ny, nz = grid.shape
        index = torch.tensor([[0, 0, 0], [0, 0, 1], [0, 1, 0], [1, 0, 0], [319, 319, 63]])
        keys = grid.ravel(index)
        assert keys.tolist() == [0, 1, nz, ny * nz, grid.num_cells - 1]

    def test_unravel_inverts_ravel(self, grid):
        g = torch.Generator().manual_seed(2)
        keys = torch.randint(0, grid.num_cells, (5000,), generator=g)
        assert torch.equal(grid.ravel(grid.unravel(keys)), keys)

    def test_sorted_keys_sort_by_x_then_y_then_z(self, grid):
        index = grid.world_to_index(_random_points(grid, 1000, seed=3))
        order = torch.argsort(grid.ravel(index))
        lexicographic = sorted(range(1000), key=lambda n: tuple(index[n].tolist()))
        assert order.tolist() == lexicographic


class TestInside:
    def test_bounds_are_half_open(self, grid):
        points = torch.tensor(
            [[-8.0, 0, 1], [8.0, 0, 1], [0, -8.0, 1], [0, 7.9999, 1], [0, 0, -0.13], [0, 0, 3.075]]
        )
        assert grid.contains(points).tolist() == [True, False, True, True, False, False]

    def test_non_finite_points_are_outside(self, grid):
        points = torch.tensor([[math.nan, 0, 1], [0, math.inf, 1], [0, 0, -math.inf], [0, 0, 1]])
        assert grid.contains(points).tolist() == [False, False, False, True]

    def test_contains_matches_index_test(self, grid):
        g = torch.Generator().manual_seed(4)
        points = torch.rand(5000, 3, generator=g) * 24 - 12  # about half outside
        inside = grid.contains(points)
        assert inside.any() and (~inside).any()
        assert torch.equal(inside, grid.contains_index(grid.world_to_index(points)))

    def test_contains_index(self, grid):
        index = torch.tensor([[0, 0, 0], [-1, 0, 0], [319, 319, 63], [0, 320, 0], [0, 0, 64]])
        assert grid.contains_index(index).tolist() == [True, False, True, False, False]
