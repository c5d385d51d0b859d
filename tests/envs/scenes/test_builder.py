"""Loading scenes into pybullet (envs.scenes.builder): bodies, segmentation, articulations."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
from scipy.spatial.transform import Rotation

from envs.classes import CLASS_INDEX
from envs.scenes import ROOM_TYPES, build_scene, make_scene
from envs.scenes.builder import set_openness

TOL = 1e-4
SEEDS = (0, 1, 2, 3, 8)


@pytest.fixture(scope="module")
def client():
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


def _link_aabb(built, name: str) -> np.ndarray:
    (x0, y0, z0), (x1, y1, z1) = p.getAABB(
        built.furniture_ids[name], 0, physicsClientId=built.client
    )
    return np.array([x0, y0, z0, x1, y1, z1])


def _penetration(a: int, b: int, client: int, link_a: int = -1) -> float:
    pts = p.getClosestPoints(a, b, 0.0, linkIndexA=link_a, physicsClientId=client)
    return min((q[8] for q in pts), default=0.0)


def _top_down_segmentation(scene, client: int, size: int = 96) -> np.ndarray:
    eye = [scene.width / 2, scene.depth / 2, scene.wall_height - 0.1]
    view = p.computeViewMatrix(eye, [scene.width / 2, scene.depth / 2, 0.0], [0, 1, 0])
    proj = p.computeProjectionMatrixFOV(120, 1.0, 0.05, 20.0)
    *_, seg = p.getCameraImage(
        size, size, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=client
    )
    return np.asarray(seg, np.int64).reshape(size, size)


class TestBodies:
    @pytest.mark.parametrize("room_type", ROOM_TYPES)
    def test_one_body_per_entity(self, client, room_type):
        scene = make_scene(room_type, 0)
        built = build_scene(scene, client)
        assert built.client == client
        assert built.scene is scene
        assert len(built.structure_ids) == 6
        assert set(built.furniture_ids) == {f.name for f in scene.furniture}
        assert set(built.object_ids) == {o.name for o in scene.objects}
        total = 6 + len(scene.furniture) + len(scene.objects)
        assert p.getNumBodies(physicsClientId=client) == total
        assert len(built.body_names) == total
        for name, body in {**built.furniture_ids, **built.object_ids}.items():
            assert built.body_names[body] == name
        for body in built.structure_ids:
            assert built.body_names[body] == "structure"

    def test_rebuild_resets_client(self, client):
        build_scene(make_scene("kitchen", 1), client)
        scene = make_scene("bathroom", 1)
        build_scene(scene, client)
        assert p.getNumBodies(physicsClientId=client) == 6 + len(scene.furniture) + len(
            scene.objects
        )

    def test_openables_have_one_joint_others_none(self, client):
        scene = make_scene("kitchen", 2)
        built = build_scene(scene, client)
        for f in scene.furniture:
            joints = p.getNumJoints(built.furniture_ids[f.name], physicsClientId=client)
            assert joints == (1 if f.openable else 0), f.name
            if f.openable:
                kind = p.getJointInfo(built.furniture_ids[f.name], 0, physicsClientId=client)[2]
                expected = (
                    p.JOINT_REVOLUTE
                    if f.model.articulation.joint == "revolute"
                    else p.JOINT_PRISMATIC
                )
                assert kind == expected

    @pytest.mark.parametrize("room_type", ROOM_TYPES)
    def test_objects_at_goal_placements(self, client, room_type):
        scene = make_scene(room_type, 1)
        built = build_scene(scene, client)
        for o, pl in zip(scene.objects, scene.placements, strict=True):
            pos, quat = p.getBasePositionAndOrientation(
                built.object_ids[o.name], physicsClientId=client
            )
            np.testing.assert_allclose(pos, pl.position, atol=TOL)
            # same rotation (quaternions q and -q are equal)
            assert abs(abs(np.dot(quat, pl.quaternion())) - 1.0) < 1e-6

    @pytest.mark.parametrize("room_type", ROOM_TYPES)
    def test_object_boxes_match_half_extents(self, client, room_type):
        """A body lies inside its scored OBB and fills it vertically."""
        scene = make_scene(room_type, 2)
        built = build_scene(scene, client)
        for o, pl in zip(scene.objects, scene.placements, strict=True):
            low, high = (
                np.asarray(v) for v in p.getAABB(built.object_ids[o.name], physicsClientId=client)
            )
            rot = np.abs(Rotation.from_euler("z", pl.yaw).as_matrix())
            half = rot @ np.asarray(o.half_extents)
            centre = np.asarray(pl.position)
            assert np.all(low >= centre - half - 5e-3), o.name
            assert np.all(high <= centre + half + 5e-3), o.name
            assert low[2] == pytest.approx(centre[2] - o.half_extents[2], abs=5e-3), o.name
            assert high[2] == pytest.approx(centre[2] + o.half_extents[2], abs=5e-3), o.name
            # turned back to yaw 0 the box is tight on every axis
            body = built.object_ids[o.name]
            p.resetBasePositionAndOrientation(
                body, pl.position, (0, 0, 0, 1), physicsClientId=client
            )
            low, high = p.getAABB(body, physicsClientId=client)
            np.testing.assert_allclose(low, centre - o.half_extents, atol=5e-3, err_msg=o.name)
            np.testing.assert_allclose(high, centre + o.half_extents, atol=5e-3, err_msg=o.name)
            p.resetBasePositionAndOrientation(
                body, pl.position, pl.quaternion(), physicsClientId=client
            )

    @pytest.mark.parametrize("room_type", ROOM_TYPES)
    def test_objects_penetrate_nothing(self, client, room_type):
        scene = make_scene(room_type, 3)
        built = build_scene(scene, client)
        others = [*built.structure_ids, *built.furniture_ids.values(), *built.object_ids.values()]
        for name, body in built.object_ids.items():
            for other in others:
                if other != body:
                    depth = _penetration(body, other, client)
                    assert depth > -5e-3, (name, built.body_names[other], depth)

    def test_objects_touch_their_support(self, client):
        scene = make_scene("living_room", 0)
        built = build_scene(scene, client)
        floor = built.structure_ids[0]
        for o, pl in zip(scene.objects, scene.placements, strict=True):
            support = floor if pl.support == "floor" else built.furniture_ids[pl.support]
            pts = p.getClosestPoints(
                built.object_ids[o.name], support, 0.01, physicsClientId=client
            )
            assert pts, f"{o.name} does not touch {pl.support}"


class TestSegmentation:
    @pytest.mark.parametrize("room_type", ROOM_TYPES)
    def test_class_lut_maps_bodies_to_classes(self, client, room_type):
        scene = make_scene(room_type, 0)
        built = build_scene(scene, client)
        lut = built.class_lut
        assert lut.dtype == np.int64
        assert len(lut) == len(built.body_names) + 1
        assert lut[0] == 0  # segmentation -1: no hit
        for body in built.structure_ids:
            assert lut[body + 1] == CLASS_INDEX["structure"]
        for f in scene.furniture:
            assert lut[built.furniture_ids[f.name] + 1] == CLASS_INDEX[f.object_type]
        for o in scene.objects:
            assert lut[built.object_ids[o.name] + 1] == CLASS_INDEX[o.object_type]

    @pytest.mark.parametrize("room_type", ROOM_TYPES)
    def test_rendered_segmentation_gives_classes(self, client, room_type):
        scene = make_scene(room_type, 1)
        built = build_scene(scene, client)
        seg = _top_down_segmentation(scene, client)
        assert seg.min() >= -1 and seg.max() < len(built.body_names)
        semantic = built.class_lut[seg + 1]
        names = {f.name: f.object_type for f in scene.furniture}
        names.update({o.name: o.object_type for o in scene.objects})
        seen = set(np.unique(seg)) - {-1}
        assert built.structure_ids[0] in seen  # the floor
        visible_objects = [b for b in seen if built.body_names[b] in built.object_ids]
        assert len(visible_objects) >= 5  # many objects are seen from above
        for body in seen:
            name = built.body_names[body]
            expected = CLASS_INDEX[names.get(name, "structure")]
            assert np.all(semantic[seg == body] == expected), name

    def test_door_link_pixels_belong_to_the_openable(self, client):
        """Pixels of the moving part carry the openable's body id (hence its class)."""
        scene = make_scene("kitchen", 0)
        built = build_scene(scene, client)
        fridge = next(f for f in scene.furniture if f.object_type == "fridge")
        body = built.furniture_ids[fridge.name]
        set_openness(built, fridge.name, 0.0)
        # look at the closed door from 1.2 m in front, at mid height
        front = fridge.to_world([(0.0, fridge.model.depth / 2 + 1.2)])[0]
        target = fridge.to_world([(0.0, 0.0)])[0]
        eye = [front[0], front[1], 1.0]
        view = p.computeViewMatrix(eye, [target[0], target[1], 1.0], [0, 0, 1])
        proj = p.computeProjectionMatrixFOV(60, 1.0, 0.05, 20.0)
        *_, seg = p.getCameraImage(
            32, 32, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=client
        )
        seg = np.asarray(seg).reshape(32, 32)
        assert seg[16, 16] == body
        assert built.class_lut[seg[16, 16] + 1] == CLASS_INDEX["fridge"]


class TestOpenness:
    @pytest.mark.parametrize("room_type", ROOM_TYPES)
    def test_goal_openness_applied(self, client, room_type):
        scene = make_scene(room_type, 2)
        built = build_scene(scene, client)
        for f in scene.openables():
            q = p.getJointState(built.furniture_ids[f.name], 0, physicsClientId=client)[0]
            assert q == pytest.approx(scene.openness[f.name] * f.model.articulation.joint_range)

    @pytest.mark.parametrize("room_type", ROOM_TYPES)
    def test_openness_moves_the_link(self, client, room_type):
        scene = make_scene(room_type, 0)
        built = build_scene(scene, client)
        assert scene.openables()
        for f in scene.openables():
            body = built.furniture_ids[f.name]
            set_openness(built, f.name, 0.0)
            closed = _link_aabb(built, f.name)
            set_openness(built, f.name, 1.0)
            q = p.getJointState(body, 0, physicsClientId=client)[0]
            assert q == pytest.approx(f.model.articulation.joint_range)
            opened = _link_aabb(built, f.name)
            assert np.abs(opened - closed).max() > 0.05, f.name
            set_openness(built, f.name, 0.5)
            half = _link_aabb(built, f.name)
            assert np.abs(half - closed).max() > 0.02, f.name
            set_openness(built, f.name, 0.0)
            np.testing.assert_allclose(_link_aabb(built, f.name), closed, atol=1e-6)

    def test_base_does_not_move(self, client):
        scene = make_scene("kitchen", 0)
        built = build_scene(scene, client)
        for f in scene.openables():
            body = built.furniture_ids[f.name]
            before = p.getAABB(body, -1, physicsClientId=client)
            set_openness(built, f.name, 1.0)
            assert p.getAABB(body, -1, physicsClientId=client) == before

    def test_drawer_slides_out_the_front(self, client):
        scene = next(
            s
            for s in (make_scene("bedroom", k) for k in range(10))
            if any(f.object_type == "drawer" for f in s.furniture)
        )
        built = build_scene(scene, client)
        drawer = next(f for f in scene.furniture if f.object_type == "drawer")
        set_openness(built, drawer.name, 0.0)
        closed = _link_aabb(built, drawer.name)
        set_openness(built, drawer.name, 1.0)
        opened = _link_aabb(built, drawer.name)
        shift = (opened[:3] + opened[3:]) / 2 - (closed[:3] + closed[3:]) / 2
        front = np.array([-math.sin(drawer.yaw), math.cos(drawer.yaw), 0.0])  # local +y
        expected = drawer.model.articulation.joint_range * front
        np.testing.assert_allclose(shift, expected, atol=1e-6)

    def test_doors_swing_out_of_the_front(self, client):
        """An opening door moves towards the front of its carcass (local +y)."""
        scene = make_scene("kitchen", 0)
        built = build_scene(scene, client)
        for f in scene.openables():
            if f.model.articulation.axis != (0, 0, 1):
                continue
            set_openness(built, f.name, 0.0)
            closed = _link_aabb(built, f.name)
            set_openness(built, f.name, 0.5)
            opened = _link_aabb(built, f.name)
            front = np.array([-math.sin(f.yaw), math.cos(f.yaw)])
            c0 = (closed[:2] + closed[3:5]) / 2
            c1 = (opened[:2] + opened[3:5]) / 2
            assert np.dot(c1 - c0, front) > 0.05, f.name
            set_openness(built, f.name, scene.openness[f.name])

    @pytest.mark.parametrize("room_type", ROOM_TYPES)
    @pytest.mark.parametrize("seed", SEEDS)
    def test_fully_open_parts_stay_clear_of_walls_and_furniture(self, client, room_type, seed):
        """Openness 1 is a legal state (task changes reach it): the moving part must not pass
        through a wall or another piece of furniture."""
        scene = make_scene(room_type, seed)
        built = build_scene(scene, client)
        clashes = []
        for f in scene.openables():
            body = built.furniture_ids[f.name]
            set_openness(built, f.name, 1.0)
            others = [*built.structure_ids]
            others += [b for n, b in built.furniture_ids.items() if n != f.name]
            for other in others:
                depth = _penetration(body, other, client, link_a=0)
                if depth < -0.01:
                    clashes.append((f.name, built.body_names[other], round(depth, 3)))
            set_openness(built, f.name, scene.openness[f.name])
        assert not clashes, clashes
