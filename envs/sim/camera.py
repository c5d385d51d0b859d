"""Pinhole camera geometry shared by rendering, intrinsics and visibility.

Convention (docs/design.md): yaw counter-clockwise from +x, pitch > 0 looks
down; camera frame x right, y down, z forward; depth is planar z-depth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

__all__ = ["Camera"]

NEAR, FAR = 0.05, 20.0


@dataclass(frozen=True)
class Camera:
    """A square-pixel pinhole camera of a given resolution and vertical FOV.

    Args:
        width: image width in pixels.
        height: image height in pixels.
        fov_deg: vertical field of view in degrees.

    Examples:
        >>> float(Camera(224, 224, 90.0).intrinsics()[0, 0])  # focal length, pixels
        112.0
    """

    width: int
    height: int
    fov_deg: float

    def intrinsics(self) -> np.ndarray:
        """The 3x3 ``K``; principal point at the image centre in pixel-index units."""
        f = (self.height / 2) / math.tan(math.radians(self.fov_deg) / 2)
        return np.array(
            [[f, 0, (self.width - 1) / 2], [0, f, (self.height - 1) / 2], [0, 0, 1]], np.float32
        )

    def projection_matrix(self, *, half_pixel_shift: bool = True) -> list[float]:
        """pybullet's projection, shifted so the rendered principal point matches ``intrinsics``.

        Args:
            half_pixel_shift: keyword-only; TinyRenderer samples pixel ``(u, v)``
                half a pixel off the OpenGL convention, and the shift (measured
                against ray tests, see ``tests/envs/sim/test_camera.py``) makes
                back-projection with ``K`` exact. OpenGL renderers (EGL) sample
                pixel centres and need no shift.

        Returns:
            The 16 column-major entries pybullet's ``getCameraImage`` takes.
        """
        matrix = list(
            p.computeProjectionMatrixFOV(self.fov_deg, self.width / self.height, NEAR, FAR)
        )
        if half_pixel_shift:
            matrix[8] += 1.0 / self.width
            matrix[9] += 1.0 / self.height
        return matrix

    @staticmethod
    def axes(yaw: float, pitch: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World directions of the camera's right, down and forward axes."""
        cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
        forward = np.array([cy * cp, sy * cp, -sp])
        up = np.array([cy * sp, sy * sp, cp])
        right = np.cross(forward, up)
        return right, -up, forward

    def view_matrix(self, eye: np.ndarray, yaw: float, pitch: float) -> list[float]:
        _, down, forward = self.axes(yaw, pitch)
        return p.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), (-down).tolist())

    @staticmethod
    def linear_depth(zbuffer: np.ndarray) -> np.ndarray:
        """OpenGL depth-buffer values to planar metres; no hit becomes 0."""
        depth = FAR * NEAR / (FAR - (FAR - NEAR) * zbuffer)
        depth[zbuffer >= 1.0] = 0.0
        return depth.astype(np.float32, copy=False)

    def project(self, points: np.ndarray, eye: np.ndarray, yaw: float, pitch: float) -> np.ndarray:
        """World points ``(N, 3)`` to ``(N, 3)`` pixel ``(u, v)`` and depth ``z``."""
        right, down, forward = self.axes(yaw, pitch)
        rel = np.asarray(points, float) - eye
        cam = np.stack([rel @ right, rel @ down, rel @ forward], -1)
        k = self.intrinsics().astype(float)
        z = cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = k[0, 0] * cam[:, 0] / z + k[0, 2]
            v = k[1, 1] * cam[:, 1] / z + k[1, 2]
        return np.stack([u, v, z], -1)

    def in_view(self, points: np.ndarray, eye: np.ndarray, yaw: float, pitch: float) -> np.ndarray:
        """Whether each world point projects inside the image, in front of the camera."""
        uvz = self.project(points, eye, yaw, pitch)
        u, v, z = uvz[:, 0], uvz[:, 1], uvz[:, 2]
        return (
            (z > NEAR)
            & (u >= -0.5)
            & (u <= self.width - 0.5)
            & (v >= -0.5)
            & (v <= self.height - 0.5)
        )
