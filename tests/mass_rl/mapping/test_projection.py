"""Depth back-projection against the simulator's camera (envs.sim.camera) and renders."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

import envs
from envs.sim.camera import Camera
from envs.sim.world import AgentPose
from mass_rl.mapping import (
    VoxelGrid,
    backproject_depth,
    camera_rotation,
    pixel_rays,
    project_points,
    world_points,
)

CAMERAS = [(32, 32, 90.0), (64, 48, 60.0), (48, 64, 120.0)]
POSES = [
    (0.0, 0.0, 1.5, 0.0, 0.0),
    (1.2, -0.7, 0.9, math.pi / 2, math.radians(30)),
    (-2.0, 3.0, 1.5, -2.5, math.radians(-30)),
    (0.3, 0.1, 1.5, math.pi, math.radians(60)),
]


def _random_depth(height: int, width: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return 0.3 + 4.0 * torch.rand(height, width, generator=g)


class TestRotation:
    @pytest.mark.parametrize("pose", POSES)
    def test_columns_are_the_simulator_camera_axes(self, pose):
        rotation = camera_rotation(torch.tensor(pose, dtype=torch.float64))
        for column, axis in zip(rotation.T, Camera.axes(pose[3], pose[4]), strict=True):
            np.testing.assert_allclose(column.numpy(), axis, atol=1e-12)

    def test_batched(self):
        poses = torch.tensor(POSES)
        batched = camera_rotation(poses.view(2, 2, 5))
        assert batched.shape == (2, 2, 3, 3)
        torch.testing.assert_close(batched.view(4, 3, 3)[3], camera_rotation(poses[3]))


class TestRays:
    def test_unit_depth_rays_invert_k(self):
        k = Camera(64, 48, 60.0).intrinsics()
        rays = pixel_rays(k, 48, 64)
        assert rays.shape == (3, 48 * 64)
        assert torch.all(rays[2] == 1)
        pixels = torch.from_numpy(k).double() @ rays.double()
        flat = torch.arange(48 * 64)
        v, u = flat // 64, flat % 64
        torch.testing.assert_close(pixels[0], u.double(), atol=1e-4, rtol=0)
        torch.testing.assert_close(pixels[1], v.double(), atol=1e-4, rtol=0)


class TestRoundTrip:
    @pytest.mark.parametrize(("width", "height", "fov"), CAMERAS)
    @pytest.mark.parametrize("pose", POSES)
    def test_backprojected_points_project_to_their_pixels(self, width, height, fov, pose):
        camera = Camera(width, height, fov)
        depth = _random_depth(height, width)
        out = backproject_depth(depth, camera.intrinsics(), torch.tensor(pose))
        assert len(out.points) == width * height
        uvz = camera.project(out.points.double().numpy(), np.array(pose[:3]), pose[3], pose[4])
        v, u = np.divmod(out.pixels.numpy(), width)
        np.testing.assert_allclose(uvz[:, 0], u, atol=1e-4)
        np.testing.assert_allclose(uvz[:, 1], v, atol=1e-4)
        np.testing.assert_allclose(uvz[:, 2], depth.reshape(-1).numpy(), atol=1e-4)

    @pytest.mark.parametrize(("width", "height", "fov"), CAMERAS)
    @pytest.mark.parametrize("pose", POSES)
    def test_project_points_matches_the_simulator(self, width, height, fov, pose):
        camera = Camera(width, height, fov)
        g = torch.Generator().manual_seed(5)
        points = torch.randn(200, 3, generator=g) * 2 + torch.tensor(pose[:3])
        ours = project_points(points, camera.intrinsics(), torch.tensor(pose))
        ref = camera.project(points.double().numpy(), np.array(pose[:3]), pose[3], pose[4])
        front = ref[:, 2] > 0.1
        np.testing.assert_allclose(ours[front].numpy(), ref[front], atol=1e-3, rtol=1e-4)

    def test_world_points_keeps_the_dense_layout(self):
        camera = Camera(32, 32, 90.0)
        depth = _random_depth(32, 32)
        depth[0, :4] = 0.0
        points, valid = world_points(depth, camera.intrinsics(), torch.tensor(POSES[1]))
        out = backproject_depth(depth, camera.intrinsics(), torch.tensor(POSES[1]))
        assert points.shape == (3, 32 * 32) and valid.sum() == 32 * 32 - 4
        torch.testing.assert_close(points[:, out.pixels].T, out.points)
        torch.testing.assert_close(points[:, 0], torch.tensor(POSES[1][:3]))  # dropped: camera


class TestDropped:
    def test_invalid_depth_is_dropped(self):
        depth = torch.full((4, 4), 2.0)
        bad = {(0, 0): 0.0, (0, 1): math.nan, (1, 2): math.inf, (2, 3): -math.inf, (3, 3): -1.0}
        for (r, c), value in bad.items():
            depth[r, c] = value
        depth[3, 0] = 10.5  # beyond the default max_range of 10 m
        out = backproject_depth(depth, Camera(4, 4, 90.0).intrinsics(), torch.tensor(POSES[0]))
        dropped = [r * 4 + c for r, c in [*bad, (3, 0)]]
        assert sorted(set(range(16)) - set(out.pixels.tolist())) == sorted(dropped)
        assert out.mask.sum() == 10 and not out.mask[0, 0] and out.mask[1, 1]
        assert torch.isfinite(out.points).all()

    def test_max_range_option(self):
        depth = torch.tensor([[1.0, 2.0], [3.0, 4.0]])
        k = Camera(2, 2, 90.0).intrinsics()
        out = backproject_depth(depth, k, torch.tensor(POSES[0]), max_range=2.5)
        assert out.pixels.tolist() == [0, 1]
        everything = backproject_depth(depth, k, torch.tensor(POSES[0]), max_range=math.inf)
        assert len(everything.pixels) == 4

    def test_points_outside_the_grid_are_dropped(self):
        grid = VoxelGrid.from_bounds((-1, -1, 0), (1, 1, 2), voxel_size=0.1)
        depth = torch.tensor([[0.5, 5.0]])
        k = np.array([[1.0, 0, 0.5], [0, 1, 0], [0, 0, 1]])
        out = backproject_depth(depth, k, torch.tensor([0.0, 0, 1, 0, 0]), grid=grid)
        assert out.pixels.tolist() == [0]
        assert grid.contains(out.points).all()


class TestShapes:
    K = Camera(4, 4, 90.0).intrinsics()
    POSE = torch.tensor(POSES[0])

    @pytest.mark.parametrize("depth", [torch.ones(16), torch.ones(1, 4, 4)])
    def test_depth_must_be_2d(self, depth):
        with pytest.raises(ValueError, match=r"depth must be a 2D \(H, W\)"):
            backproject_depth(depth, self.K, self.POSE)

    @pytest.mark.parametrize(
        "k",
        [
            np.eye(3)[:, :2],
            np.eye(4),
            np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 2]]),
            np.zeros((3, 3)),
        ],
    )
    def test_bad_intrinsics(self, k):
        with pytest.raises(ValueError, match=r"intrinsics K must"):
            backproject_depth(torch.ones(4, 4), k, self.POSE)

    @pytest.mark.parametrize("pose", [torch.zeros(4), torch.zeros(1, 5), torch.zeros(6)])
    def test_pose_must_have_five_numbers(self, pose):
        with pytest.raises(ValueError, match=r"pose must have shape \(5,\)"):
            backproject_depth(torch.ones(4, 4), self.K, pose)

    def test_pose_must_be_finite(self):
        with pytest.raises(ValueError, match="pose must be finite"):
            backproject_depth(torch.ones(4, 4), self.K, torch.tensor([0, 0, math.nan, 0, 0]))

    def test_points_must_be_n_by_3(self):
        with pytest.raises(ValueError, match=r"points must have shape \(N, 3\)"):
            project_points(torch.zeros(3), self.K, self.POSE)

    def test_max_range_must_be_positive(self):
        with pytest.raises(ValueError, match="max_range"):
            backproject_depth(torch.ones(4, 4), self.K, self.POSE, max_range=0.0)


# -- against a rendered frame ------------------------------------------------------------------
def _relative_to_world(points: np.ndarray, task) -> np.ndarray:
    """Points in the episode-start frame (the agent's pose frame) back to the simulator's world."""
    start = AgentPose(*task.start_cell, task.start_yaw_index)
    c, s = math.cos(start.yaw), math.sin(start.yaw)
    x, y = points[:, 0], points[:, 1]
    eye = start.eye()
    return np.stack([eye[0] + c * x - s * y, eye[1] + s * x + c * y, points[:, 2]], 1)


@pytest.fixture(scope="module")
def frame():
    sim = envs.RearrangeSim(width=64, height=64, privileged=True)
    try:
        sim.reset(envs.make_task("bathroom", 0, 0))
        obs, *_ = sim.step("look_down")  # 30 degrees down: floor, fixtures and objects in view
        bodies = obs["privileged"]["instance"] - 1  # pybullet body per pixel, -1 = no hit
        objects = {sim.world.body_of_object(k): k for k in range(len(sim.world.objects))}
        poses = {body: sim.world.object_pose(k) for body, k in objects.items()}
        yield obs, bodies, poses, sim.world.built.structure_ids[0], sim.task
    finally:
        sim.close()


class TestRenderedFrame:
    def test_floor_pixels_land_on_the_floor(self, frame):
        obs, bodies, _, floor, _ = frame
        out = backproject_depth(obs["depth"], obs["intrinsics"], obs["pose"])
        on_floor = torch.from_numpy(bodies.reshape(-1) == floor)[out.pixels]
        assert on_floor.sum() > 500
        assert out.points[on_floor, 2].abs().max() < 0.01

    def test_object_pixels_land_in_the_objects_box(self, frame):
        obs, bodies, poses, _, task = frame
        ids, counts = np.unique(bodies[np.isin(bodies, list(poses))], return_counts=True)
        body = int(ids[np.argmax(counts)])
        assert counts.max() >= 20
        out = backproject_depth(obs["depth"], obs["intrinsics"], obs["pose"])
        mine = torch.from_numpy(bodies.reshape(-1) == body)[out.pixels]
        points = _relative_to_world(out.points[mine].double().numpy(), task)
        pose = poses[body]
        local = Rotation.from_quat(pose.rotation).inv().apply(points - np.array(pose.position))
        excess = np.abs(local) - np.array(pose.half_extents)
        assert excess.max() < VoxelGrid().voxel_size  # within one voxel of the object's box
