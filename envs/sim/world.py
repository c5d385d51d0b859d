"""The pybullet world of one room: object state, free floor and visibility.

:class:`World` owns a DIRECT pybullet client with a scene loaded. It moves
objects and openables, keeps the navigation grid in step with open doors,
renders, and answers geometric questions (is this point visible from that
pose, where are the interactable poses of an object). The simulator, the
task generator and the expert share it, so all three agree on geometry.
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass

import numpy as np
import pybullet as p
from scipy import ndimage

from envs.poses import ObjectPose, obb_corners
from envs.scenes.builder import HIDDEN_POSITION, BuiltScene, build_scene, set_openness
from envs.scenes.layout import AGENT_RADIUS, GRID_STEP, Placement, SceneSpec, free_floor
from envs.sim.camera import Camera

__all__ = ["CAMERA_HEIGHTS", "PITCHES", "RENDERERS", "AgentPose", "World"]

CAMERA_HEIGHTS = {True: 1.5, False: 0.9}  # standing -> camera height, metres
PITCHES = tuple(math.radians(d) for d in (-30, 0, 30, 60))  # index 1 is level
YAWS = tuple(k * math.pi / 2 for k in range(4))
VISIBILITY_DISTANCE = 1.5
RENDERERS = {"tiny": p.ER_TINY_RENDERER, "egl": p.ER_BULLET_HARDWARE_OPENGL}


@dataclass(frozen=True)
class AgentPose:
    """The agent on the grid: cell, heading (index of 90-degree steps), pitch index, standing."""

    i: int
    j: int
    yaw_index: int
    pitch_index: int = 1
    standing: bool = True

    @property
    def yaw(self) -> float:
        return YAWS[self.yaw_index % 4]

    @property
    def pitch(self) -> float:
        return PITCHES[self.pitch_index]

    def eye(self) -> np.ndarray:
        return np.array(
            [(self.i + 0.5) * GRID_STEP, (self.j + 0.5) * GRID_STEP, CAMERA_HEIGHTS[self.standing]]
        )


class World:
    """A loaded room whose objects and openables can be moved and queried.

    Args:
        camera: the camera used to render and to test visibility.
        renderer: keyword-only; ``"tiny"`` (pybullet's CPU TinyRenderer, the
            default) or ``"egl"`` (pybullet's EGL plugin: OpenGL on a GPU).

    Raises:
        ValueError: for an unknown renderer.
        RuntimeError: when ``"egl"`` is asked for and the plugin does not load.

    Examples:
        >>> from envs.scenes import make_scene
        >>> world = World(Camera(64, 64, 90.0))
        >>> world.load(make_scene("bathroom", 0))
        >>> world.free.dtype
        dtype('bool')
    """

    def __init__(self, camera: Camera, *, renderer: str = "tiny"):
        if renderer not in RENDERERS:
            raise ValueError(f"unknown renderer {renderer!r}; valid: {', '.join(RENDERERS)}")
        self.camera = camera
        self.renderer = renderer
        self.client = p.connect(p.DIRECT)
        self.built: BuiltScene | None = None
        if renderer == "egl":
            _load_egl_plugin(self.client)
        self._renderer_flag = RENDERERS[renderer]
        self._projection = camera.projection_matrix(half_pixel_shift=renderer == "tiny")

    def close(self) -> None:
        if self.client >= 0 and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = -1

    # -- state ---------------------------------------------------------------------------------
    def load(self, scene: SceneSpec) -> None:
        """Build ``scene`` unless it is already loaded, then restore its goal state."""
        if self.built is None or self.built.scene is not scene:
            self.built = build_scene(scene, self.client)
            self.scene = scene
            self.objects = scene.objects
            self.openables = scene.openables()
            self._static_free = free_floor(scene)
            self._object_bodies = np.array([self.built.object_ids[o.name] for o in self.objects])
            self._openable_bodies = np.array(
                [self.built.furniture_ids[f.name] for f in self.openables], int
            )
            n = len(self.built.body_names)
            self.body_object = np.full(
                n + 1, -1, np.int64
            )  # segmentation value + 1 -> object index
            self.body_object[self._object_bodies + 1] = np.arange(len(self.objects))
            self.body_openable = np.full(n + 1, -1, np.int64)
            self.body_openable[self._openable_bodies + 1] = np.arange(len(self.openables))
        self.set_state(scene.placements, scene.openness)

    def set_state(self, placements: tuple[Placement, ...], openness: dict[str, float]) -> None:
        """Put every object at ``placements`` and every openable at ``openness``."""
        self.placements = list(placements)
        self.held: int | None = None
        for body, placement in zip(self._object_bodies, placements, strict=True):
            p.resetBasePositionAndOrientation(
                int(body), placement.position, placement.quaternion(), physicsClientId=self.client
            )
        self.openness = {f.name: float(openness[f.name]) for f in self.openables}
        for name, value in self.openness.items():
            set_openness(self.built, name, value)
        self._update_free()

    def place(self, index: int, placement: Placement) -> None:
        """Put object ``index`` at ``placement`` (releasing it if held)."""
        self.placements[index] = placement
        if self.held == index:
            self.held = None
        p.resetBasePositionAndOrientation(
            int(self._object_bodies[index]),
            placement.position,
            placement.quaternion(),
            physicsClientId=self.client,
        )

    def hold(self, index: int) -> None:
        """Take object ``index`` into the agent's hand (its body leaves the scene)."""
        self.held = index
        p.resetBasePositionAndOrientation(
            int(self._object_bodies[index]),
            HIDDEN_POSITION,
            (0, 0, 0, 1),
            physicsClientId=self.client,
        )

    def set_open(self, name: str, value: float) -> None:
        self.openness[name] = float(value)
        set_openness(self.built, name, value)
        self._update_free()

    def _update_free(self) -> None:
        free = self._static_free.copy()
        for body, f in zip(self._openable_bodies, self.openables, strict=True):
            if self.openness[f.name] > 0:
                free &= ~self._disk_hits_box(p.getAABB(int(body), 0, physicsClientId=self.client))
        self.free = free

    def _disk_hits_box(self, aabb) -> np.ndarray:
        (x0, y0, _), (x1, y1, _) = aabb
        nx, ny = self.free_shape
        gx = ((np.arange(nx) + 0.5) * GRID_STEP)[:, None]
        gy = ((np.arange(ny) + 0.5) * GRID_STEP)[None, :]
        dx = np.maximum(np.maximum(x0 - gx, gx - x1), 0)
        dy = np.maximum(np.maximum(y0 - gy, gy - y1), 0)
        return dx * dx + dy * dy < AGENT_RADIUS**2

    @property
    def free_shape(self) -> tuple[int, int]:
        return self._static_free.shape

    def reachable(self, i: int, j: int) -> np.ndarray:
        """Free cells connected to cell ``(i, j)`` (4-connected)."""
        labels, _ = ndimage.label(self.free)
        if not self.free[i, j]:
            return np.zeros_like(self.free)
        return labels == labels[i, j]

    # -- poses -----------------------------------------------------------------------------------
    def object_pose(self, index: int, *, hand: np.ndarray | None = None) -> ObjectPose:
        spec = self.objects[index]
        placement = self.placements[index]
        position = tuple(
            float(v)
            for v in (hand if (self.held == index and hand is not None) else placement.position)
        )
        return ObjectPose(
            spec.name,
            spec.object_type,
            position,
            placement.quaternion(),
            spec.half_extents,
            None,
            True,
        )

    def openable_pose(self, index: int) -> ObjectPose:
        f = self.openables[index]
        return ObjectPose(
            f.name, f.object_type, (f.x, f.y, f.z), (0, 0, 0, 1), None, self.openness[f.name], False
        )

    def poses(self, *, hand: np.ndarray | None = None) -> list[ObjectPose]:
        """Scored poses of every pickupable and openable, in a fixed order."""
        objects = [self.object_pose(k, hand=hand) for k in range(len(self.objects))]
        return objects + [self.openable_pose(k) for k in range(len(self.openables))]

    # -- rendering and visibility --------------------------------------------------------------
    def render(self, pose: AgentPose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """RGB (uint8 HxWx3), planar depth (float32 HxW) and the body segmentation (int32 HxW)."""
        view = self.camera.view_matrix(pose.eye(), pose.yaw, pose.pitch)
        _, _, rgba, zbuffer, seg = p.getCameraImage(
            self.camera.width,
            self.camera.height,
            view,
            self._projection,
            renderer=self._renderer_flag,
            shadow=0,
            physicsClientId=self.client,
        )
        rgba = np.asarray(rgba, np.uint8).reshape(self.camera.height, self.camera.width, 4)
        zbuffer = np.asarray(zbuffer, np.float32).reshape(self.camera.height, self.camera.width)
        seg = np.asarray(seg, np.int32).reshape(self.camera.height, self.camera.width)
        return rgba[..., :3].copy(), self.camera.linear_depth(zbuffer), seg

    def openable_distance(self, index: int, eye: np.ndarray) -> float:
        (x0, y0, z0), (x1, y1, z1) = p.getAABB(
            int(self._openable_bodies[index]), -1, physicsClientId=self.client
        )
        nearest = np.clip(eye, (x0, y0, z0), (x1, y1, z1))
        return float(np.linalg.norm(nearest - eye))

    def sample_points(self, index: int, placement: Placement | None = None) -> np.ndarray:
        """Points of object ``index``'s box that count for visibility: centre and shrunk corners."""
        placement = placement or self.placements[index]
        spec = self.objects[index]
        pose = ObjectPose(
            spec.name,
            spec.object_type,
            placement.position,
            placement.quaternion(),
            spec.half_extents,
            None,
            True,
        )
        centre = np.asarray(placement.position)
        corners = centre + 0.7 * (obb_corners(pose) - centre)
        return np.vstack([centre, corners])

    def openable_points(self, index: int) -> np.ndarray:
        f = self.openables[index]
        front = f.to_world([(0.0, f.model.depth / 2 + 0.02)])[0]
        zs = f.z + np.array([0.25, 0.5, 0.75]) * f.model.height
        return np.array([[front[0], front[1], z] for z in zs])

    def visible_points(
        self, eye: np.ndarray, points: np.ndarray, *, target: int | None
    ) -> np.ndarray:
        """Which points a ray from ``eye`` reaches unblocked (or hits ``target`` body first)."""
        results = p.rayTestBatch(
            [eye.tolist()] * len(points), points.tolist(), physicsClientId=self.client
        )
        ok = np.zeros(len(points), bool)
        for k, (body, _, fraction, _, _) in enumerate(results):
            ok[k] = body == -1 or fraction > 0.995 or (target is not None and body == target)
        return ok

    def interactable_poses(
        self,
        points: np.ndarray,
        reachable: np.ndarray,
        *,
        target: int | None,
        distance: str = "centre",
        first_only: bool = False,
    ) -> list[AgentPose]:
        """Agent poses on ``reachable`` cells from which ``points`` are visible within reach.

        Args:
            points: sample points of the target (the first is its centre).
            reachable: bool grid of cells the agent may stand on.
            target: the body the rays may hit (``None`` when the target is absent, e.g. a goal).
            distance: ``"centre"`` measures reach to ``points[0]``; ``"nearest"`` to the
                nearest point.
            first_only: stop at the first pose found (an existence test).

        Returns:
            The poses, sorted by cell then heading, pitch and standing.
        """
        centre = points[0]
        cells = np.argwhere(reachable)
        xy = (cells + 0.5) * GRID_STEP
        near = np.hypot(xy[:, 0] - centre[0], xy[:, 1] - centre[1]) <= VISIBILITY_DISTANCE
        poses = []
        for i, j in cells[near]:
            for standing in (True, False):
                eye = AgentPose(int(i), int(j), 0, 1, standing).eye()
                dists = np.linalg.norm(points - eye, axis=1)
                reach = dists[0] if distance == "centre" else dists.min()
                if reach > VISIBILITY_DISTANCE:
                    continue
                clear = self.visible_points(eye, points, target=target)
                if not clear.any():
                    continue
                for yaw_index in range(4):
                    for pitch_index in range(4):
                        pose = AgentPose(int(i), int(j), yaw_index, pitch_index, standing)
                        if (self.camera.in_view(points, eye, pose.yaw, pose.pitch) & clear).any():
                            poses.append(pose)
                            if first_only:
                                return poses
        return poses

    def visible(self, pose: AgentPose) -> tuple[list[int], list[int]]:
        """Objects and openables visible from ``pose`` within reach (RoomR's "visible").

        Visibility is geometric (a clear ray from the eye to a sample point in
        the view frustum), so it does not depend on the image resolution; the
        expert and the task generator use the same test.

        Returns:
            Indices of visible pickupables (centre within 1.5 m) and of visible
            openables (nearest point within 1.5 m).
        """
        return self.visible_objects(pose), self.visible_openables(pose)

    def visible_objects(self, pose: AgentPose) -> list[int]:
        """Visible pickupables whose box centre is within 1.5 m of the camera."""
        eye = pose.eye()
        centres = np.array([pl.position for pl in self.placements])
        near = np.flatnonzero(np.linalg.norm(centres - eye, axis=1) <= VISIBILITY_DISTANCE)
        return [
            int(k)
            for k in near
            if k != self.held
            and self._sees(pose, self.sample_points(int(k)), self.body_of_object(int(k)))
        ]

    def visible_openables(self, pose: AgentPose) -> list[int]:
        """Visible openables whose nearest point is within 1.5 m of the camera."""
        eye = pose.eye()
        return [
            k
            for k in range(len(self.openables))
            if self.openable_distance(k, eye) <= VISIBILITY_DISTANCE
            and self._sees(pose, self.openable_points(k), self.body_of_openable(k))
        ]

    def _sees(self, pose: AgentPose, points: np.ndarray, body: int) -> bool:
        eye = pose.eye()
        inside = self.camera.in_view(points, eye, pose.yaw, pose.pitch)
        return bool(inside.any() and self.visible_points(eye, points[inside], target=body).any())

    def body_of_object(self, index: int) -> int:
        return int(self._object_bodies[index])

    def body_of_openable(self, index: int) -> int:
        return int(self._openable_bodies[index])

    def drop_point(self, pose: AgentPose, index: int) -> Placement:
        """Where a held object lands when released without snapping: on what is ahead.

        The object falls straight down at a point up to 0.5 m ahead (short of
        any wall or furniture in the way) and rests on the highest thing under
        its footprint, so it never sinks into a neighbour.
        """
        half_extents = self.objects[index].half_extents
        eye = pose.eye()
        ahead = np.array([math.cos(pose.yaw), math.sin(pose.yaw), 0.0])
        hit = p.rayTest(eye.tolist(), (eye + ahead).tolist(), physicsClientId=self.client)[0]
        radius = math.hypot(half_extents[0], half_extents[1])
        reach = (hit[2] if hit[0] != -1 else 1.0) - radius - 0.02
        point = eye + ahead * max(min(0.5, reach), 0.0)
        side = np.array([-ahead[1], ahead[0], 0.0])
        offsets = [(0, 0), (1, 1), (1, -1), (-1, 1), (-1, -1)]
        starts = [
            point + a * half_extents[0] * ahead + b * half_extents[1] * side for a, b in offsets
        ]
        ends = [[s[0], s[1], -0.5] for s in starts]
        hits = p.rayTestBatch([s.tolist() for s in starts], ends, physicsClientId=self.client)
        body, z = max(
            ((h[0], h[3][2]) for h in hits if h[0] != -1), key=lambda bz: bz[1], default=(-1, 0.0)
        )
        name = self.built.body_names[body] if body != -1 else "floor"
        support = "floor" if name == "structure" else name
        landing = (float(point[0]), float(point[1]), float(z + half_extents[2]))
        return self._settle(index, Placement(landing, pose.yaw, support))

    def _settle(self, index: int, placement: Placement) -> Placement:
        """Rest a dropped object on top of any body it overlaps (neighbours the rays missed)."""
        body = self.body_of_object(index)
        half_height = self.objects[index].half_extents[2]
        x, y, z = placement.position
        support = placement.support
        for _ in range(4):
            p.resetBasePositionAndOrientation(
                body, (x, y, z), placement.quaternion(), physicsClientId=self.client
            )
            hit = [
                other for other in range(len(self.built.body_names)) if self._overlap(body, other)
            ]
            if not hit:
                break
            tops = [(p.getAABB(o, -1, physicsClientId=self.client)[1][2], o) for o in hit]
            top, other = max(tops)
            z, support = top + half_height + 1e-3, self.built.body_names[other]
        p.resetBasePositionAndOrientation(
            body, HIDDEN_POSITION, (0, 0, 0, 1), physicsClientId=self.client
        )
        return Placement((x, y, z), placement.yaw, support)

    def _overlap(self, body: int, other: int) -> bool:
        # a direct query per body: without stepping, pybullet's broadphase is stale
        if other == body:
            return False
        contacts = p.getClosestPoints(body, other, 0.0, physicsClientId=self.client)
        return any(c[8] < -1e-3 for c in contacts)


def _load_egl_plugin(client: int) -> None:
    """Load pybullet's EGL renderer into ``client`` (hardware OpenGL without a display)."""
    spec = importlib.util.find_spec("eglRenderer")
    plugin = -1
    if spec is not None and spec.origin:
        plugin = p.loadPlugin(spec.origin, "_eglRendererPlugin", physicsClientId=client)
    if plugin < 0:
        p.disconnect(client)
        raise RuntimeError(
            "renderer='egl' needs pybullet's eglRenderer plugin and a GPU with EGL drivers, "
            "and the plugin did not load; use renderer='tiny' (CPU)"
        )
