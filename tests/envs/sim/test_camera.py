"""Pinhole geometry (envs.sim.camera): intrinsics, projection and planar depth vs rendering."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from envs.scenes import make_scene
from envs.sim.camera import FAR, NEAR, Camera
from envs.sim.world import AgentPose, World

RES = 48


def _unproject(camera: Camera, u, v, z, eye, yaw, pitch) -> np.ndarray:
    """Pixel-index coordinates and planar depth back to world points, with K and Camera.axes."""
    k = camera.intrinsics().astype(float)
    right, down, forward = Camera.axes(yaw, pitch)
    u, v, z = (np.asarray(a, float) for a in (u, v, z))
    x = (u - k[0, 2]) / k[0, 0] * z
    y = (v - k[1, 2]) / k[1, 1] * z
    return eye + x[:, None] * right + y[:, None] * down + z[:, None] * forward


@pytest.fixture(scope="module")
def world():
    w = World(Camera(RES, RES, 90.0))
    w.load(make_scene("kitchen", 0))
    yield w
    w.close()


def _centre_cell(world: World) -> tuple[int, int]:
    cells = np.argwhere(world.free)
    centre = np.array(world.free_shape) / 2
    i, j = cells[np.argmin(np.linalg.norm(cells - centre, axis=1))]
    return int(i), int(j)


class TestIntrinsics:
    def test_benchmark_default(self):
        k = Camera(224, 224, 90.0).intrinsics()
        assert k.shape == (3, 3) and k.dtype == np.float32
        np.testing.assert_allclose(k, [[112, 0, 111.5], [0, 112, 111.5], [0, 0, 1]], atol=1e-5)

    @pytest.mark.parametrize(("w", "h", "fov"), [(32, 32, 90.0), (64, 48, 60.0), (48, 64, 120.0)])
    def test_square_pixels_vertical_fov(self, w, h, fov):
        k = Camera(w, h, fov).intrinsics()
        f = (h / 2) / math.tan(math.radians(fov) / 2)
        assert k[0, 0] == pytest.approx(f) and k[1, 1] == pytest.approx(f)
        assert k[0, 2] == pytest.approx((w - 1) / 2) and k[1, 2] == pytest.approx((h - 1) / 2)
        assert k[0, 1] == 0 and k[1, 0] == 0 and k[2, 2] == 1

    def test_projection_matrix_fov(self):
        proj = np.array(Camera(64, 64, 90.0).projection_matrix()).reshape(4, 4).T
        assert proj[1, 1] == pytest.approx(1.0 / math.tan(math.radians(45)), rel=1e-5)
        assert proj[0, 0] == pytest.approx(proj[1, 1], rel=1e-5)


class TestAxes:
    @pytest.mark.parametrize("yaw", [0.0, math.pi / 2, math.pi, -math.pi / 2, 0.3])
    @pytest.mark.parametrize("pitch", [-math.pi / 6, 0.0, math.pi / 6, math.pi / 3])
    def test_orthonormal_right_handed(self, yaw, pitch):
        right, down, forward = Camera.axes(yaw, pitch)
        frame = np.stack([right, down, forward])
        np.testing.assert_allclose(frame @ frame.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(
            np.cross(right, down), forward, atol=1e-12
        )  # x right, y down, z fwd
        assert right[2] == pytest.approx(0.0, abs=1e-12)  # no roll

    def test_conventions(self):
        right, down, forward = Camera.axes(0.0, 0.0)
        np.testing.assert_allclose(forward, [1, 0, 0], atol=1e-12)  # yaw 0 looks along +x
        np.testing.assert_allclose(right, [0, -1, 0], atol=1e-12)
        np.testing.assert_allclose(down, [0, 0, -1], atol=1e-12)
        _, _, forward = Camera.axes(math.pi / 2, 0.0)  # counter-clockwise
        np.testing.assert_allclose(forward, [0, 1, 0], atol=1e-12)
        _, _, forward = Camera.axes(0.0, math.radians(30))  # pitch > 0 looks down
        assert forward[2] < 0


class TestProjection:
    @pytest.mark.parametrize(("yaw", "pitch"), [(0.0, 0.0), (1.2, 0.5), (-2.0, -0.4)])
    def test_project_unproject_roundtrip(self, yaw, pitch):
        camera = Camera(40, 30, 75.0)
        eye = np.array([1.0, 2.0, 1.5])
        rng = np.random.default_rng(0)
        u = rng.uniform(-0.5, 39.5, 50)
        v = rng.uniform(-0.5, 29.5, 50)
        z = rng.uniform(0.2, 8.0, 50)
        world_pts = _unproject(camera, u, v, z, eye, yaw, pitch)
        uvz = camera.project(world_pts, eye, yaw, pitch)
        np.testing.assert_allclose(uvz, np.stack([u, v, z], -1), atol=1e-6)
        assert camera.in_view(world_pts, eye, yaw, pitch).all()

    def test_principal_point_is_the_optical_axis(self):
        camera = Camera(RES, RES, 90.0)
        eye = np.zeros(3)
        _, _, forward = Camera.axes(0.7, 0.2)
        uvz = camera.project(eye + 3.0 * forward[None], eye, 0.7, 0.2)[0]
        k = camera.intrinsics()
        np.testing.assert_allclose(uvz, [k[0, 2], k[1, 2], 3.0], atol=1e-6)

    def test_in_view_rejects_behind_and_outside(self):
        camera = Camera(RES, RES, 90.0)
        eye = np.zeros(3)
        pts = np.array([[-1.0, 0, 0], [1.0, 0, 0], [1.0, 1.2, 0], [1.0, 0, 1.2], [0.01, 0, 0]])
        np.testing.assert_array_equal(
            camera.in_view(pts, eye, 0.0, 0.0), [False, True, False, False, False]
        )

    def test_field_of_view_edges(self):
        camera = Camera(RES, RES, 90.0)
        eye = np.zeros(3)
        inside = np.array([[1.0, 0.0, 0.99], [1.0, 0.99, 0.0]])  # 45 deg half FOV
        outside = np.array([[1.0, 0.0, 1.05], [1.0, -1.05, 0.0]])
        assert camera.in_view(inside, eye, 0.0, 0.0).all()
        assert not camera.in_view(outside, eye, 0.0, 0.0).any()


class TestLinearDepth:
    def test_near_far_and_no_hit(self):
        zbuf = np.array([0.0, 1.0, 0.5], np.float32)
        depth = Camera.linear_depth(zbuf.copy())
        assert depth.dtype == np.float32
        assert depth[0] == pytest.approx(NEAR)
        assert depth[1] == 0.0
        expected = FAR * NEAR / (FAR - (FAR - NEAR) * 0.5)
        assert depth[2] == pytest.approx(expected, rel=1e-5)

    def test_no_hit_pixels_are_zero(self, world):
        # stand far outside the room, looking away from it: nothing is hit
        pose = AgentPose(-40, 2, 2)
        _, depth, seg = world.render(pose)
        assert (seg == -1).all()
        assert (depth == 0).all()


class TestRenderedDepth:
    @staticmethod
    def _errors(world: World, pose: AgentPose, *, yaw=None, pitch=None):
        """Per sampled pixel: (rayTest distance - back-projected distance), smooth pixels only."""
        camera = world.camera
        yaw = pose.yaw if yaw is None else yaw
        pitch = pose.pitch if pitch is None else pitch
        eye = pose.eye()
        view = camera.view_matrix(eye, yaw, pitch)
        *_, zbuffer, _ = p.getCameraImage(
            camera.width,
            camera.height,
            view,
            camera.projection_matrix(),
            renderer=p.ER_TINY_RENDERER,
            shadow=0,
            physicsClientId=world.client,
        )
        depth = camera.linear_depth(np.asarray(zbuffer, np.float32).reshape(RES, RES))
        vs, us = np.mgrid[1 : RES - 1 : 3, 1 : RES - 1 : 3]
        us, vs = us.ravel(), vs.ravel()
        patches = np.stack([depth[vs + dv, us + du] for dv in (-1, 0, 1) for du in (-1, 0, 1)])
        keep = (depth[vs, us] > 0) & (np.ptp(patches, axis=0) < 0.2)  # away from depth edges
        us, vs = us[keep], vs[keep]
        pts = _unproject(camera, us, vs, depth[vs, us], eye, yaw, pitch)
        dist = np.linalg.norm(pts - eye, axis=1)
        ends = eye + (pts - eye) / dist[:, None] * (dist[:, None] + 2.0)
        hits = p.rayTestBatch(
            [eye.tolist()] * len(pts), ends.tolist(), physicsClientId=world.client
        )
        hit = np.array([h[2] for h in hits]) * (dist + 2.0)
        return hit - dist

    def test_world_render_matches_getcameraimage(self, world):
        pose = AgentPose(*_centre_cell(world), 1, 2, True)
        rgb, depth, seg = world.render(pose)
        assert rgb.shape == (RES, RES, 3) and rgb.dtype == np.uint8
        assert depth.shape == (RES, RES) and depth.dtype == np.float32
        assert seg.shape == (RES, RES)
        assert (depth > 0).all()  # a closed room: every pixel hits something

    def test_walls_seen_squarely_have_constant_depth(self, world):
        """Planar (not radial) depth: a wall facing the camera has one depth across the image."""
        i, j = _centre_cell(world)
        pose = AgentPose(i, j, 0, 1, True)  # facing +x: the east wall
        _, depth, seg = world.render(pose)
        east_wall = world.built.structure_ids[5]
        wall = seg == east_wall
        assert wall.sum() > 20
        expected = world.scene.width - pose.eye()[0]
        np.testing.assert_allclose(depth[wall], expected, atol=0.01)

    @pytest.mark.parametrize(
        ("yaw_index", "pitch_index", "extra_yaw"),
        [(0, 1, 0.0), (1, 2, 0.0), (2, 3, 0.0), (3, 0, 0.0), (0, 1, 0.6), (1, 2, -0.4)],
    )
    def test_depth_agrees_with_ray_tests(self, world, yaw_index, pitch_index, extra_yaw):
        """Back-projecting depth with K and the pose lands on the surface a ray hits.

        Checks together that depth is planar z in metres and that the intrinsics in the
        observation describe the rendered image (principal point and focal length).
        """
        pose = AgentPose(*_centre_cell(world), yaw_index, pitch_index, True)
        err = self._errors(world, pose, yaw=pose.yaw + extra_yaw)
        assert len(err) > 50
        assert np.median(np.abs(err)) < 0.005, np.median(np.abs(err))
        assert np.percentile(np.abs(err), 90) < 0.02, np.percentile(np.abs(err), 90)
