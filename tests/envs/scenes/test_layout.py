"""Procedural room layout (envs.scenes.layout): the scene rules of issue 2, on pure data."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from scipy import ndimage

from envs.classes import CLASSES, FURNITURE_TYPES, OPENABLE_TYPES, PICKUPABLE_TYPES
from envs.scenes import layout
from envs.scenes.furniture import FURNITURE_MODELS
from envs.scenes.layout import GRID_STEP, ROOM_PLANS, ROOM_TYPES, free_floor, make_scene
from envs.scenes.objects import OBJECT_MODELS

SEEDS = (*range(10), 123456, 10**12)
CASES = [(room_type, seed) for room_type in ROOM_TYPES for seed in SEEDS]
CASE_IDS = [f"{room_type}-{seed}" for room_type, seed in CASES]
TOL = 1e-6


def _on_grid(value: float) -> bool:
    return abs(value / GRID_STEP - round(value / GRID_STEP)) < 1e-9


def _overlap_area(a, b) -> float:
    """Area of the intersection of two (x0, y0, x1, y1) rectangles."""
    dx = min(a[2], b[2]) - max(a[0], b[0])
    dy = min(a[3], b[3]) - max(a[1], b[1])
    return max(dx, 0.0) * max(dy, 0.0)


def _inside(inner, outer, tol=TOL) -> bool:
    return (
        inner[0] >= outer[0] - tol
        and inner[1] >= outer[1] - tol
        and inner[2] <= outer[2] + tol
        and inner[3] <= outer[3] + tol
    )


@pytest.fixture(scope="module", params=CASES, ids=CASE_IDS)
def scene(request):
    return make_scene(*request.param)


class TestRoomShape:
    def test_room_types(self):
        assert set(ROOM_TYPES) == {"kitchen", "living_room", "bedroom", "bathroom"}

    def test_size_in_range_and_on_grid(self, scene):
        for side in (scene.width, scene.depth):
            assert 3.0 <= side <= 8.0
            assert _on_grid(side), side
        assert scene.grid_shape() == (round(scene.width / 0.25), round(scene.depth / 0.25))

    def test_room_type_and_seed_recorded(self, scene):
        assert scene.room_type in ROOM_TYPES
        assert scene.seed >= 0


class TestFurniture:
    def test_footprints_inside_room(self, scene):
        room = (0.0, 0.0, scene.width, scene.depth)
        for f in scene.furniture:
            assert _inside(f.footprint(), room), (f.name, f.footprint(), room)

    def test_yaws_are_quarter_turns(self, scene):
        for f in scene.furniture:
            assert abs(f.yaw / (math.pi / 2) - round(f.yaw / (math.pi / 2))) < 1e-9, f.name

    def test_floor_footprints_do_not_overlap(self, scene):
        floor = [f for f in scene.furniture if f.z == 0]
        for a in range(len(floor)):
            for b in range(a + 1, len(floor)):
                fa, fb = floor[a], floor[b]
                area = _overlap_area(fa.footprint(), fb.footprint())
                assert area < 1e-9, (fa.name, fb.name, area)

    def test_raised_items_stand_on_a_counter(self, scene):
        counters = [f for f in scene.furniture if f.object_type == "counter"]
        for f in scene.furniture:
            if f.z == 0:
                continue
            hosts = [
                c
                for c in counters
                if abs(c.model.height - f.z) < 1e-9 and _inside(f.footprint(), c.footprint())
            ]
            assert hosts, f"{f.name} at z={f.z} stands on no counter"

    def test_names_unique(self, scene):
        names = [f.name for f in scene.furniture] + [o.name for o in scene.objects]
        assert len(names) == len(set(names))

    def test_types_are_classes(self, scene):
        for f in scene.furniture:
            assert f.object_type in FURNITURE_TYPES or f.object_type in OPENABLE_TYPES
            assert f.openable == (f.object_type in OPENABLE_TYPES)

    def test_openness_in_unit_interval(self, scene):
        assert set(scene.openness) == {f.name for f in scene.openables()}
        for value in scene.openness.values():
            assert 0.0 <= value <= 1.0


class TestFreeFloor:
    def test_one_connected_component(self, scene):
        free = free_floor(scene)
        assert free.shape == scene.grid_shape()
        assert free.dtype == bool
        _, count = ndimage.label(free)
        assert count == 1

    def test_free_cells_clear_of_walls_and_furniture(self, scene):
        free = free_floor(scene)
        r = layout.AGENT_RADIUS
        for i, j in np.argwhere(free):
            x, y = scene.cell_centre(int(i), int(j))
            assert r - TOL <= x <= scene.width - r + TOL
            assert r - TOL <= y <= scene.depth - r + TOL
            for f in scene.furniture:
                x0, y0, x1, y1 = f.footprint()
                dx, dy = max(x0 - x, x - x1, 0.0), max(y0 - y, y - y1, 0.0)
                assert math.hypot(dx, dy) >= r - TOL, (f.name, i, j)

    def test_reasonable_free_area(self, scene):
        free = free_floor(scene)
        assert free.sum() >= 4


class TestObjects:
    def test_count(self, scene):
        assert 15 <= len(scene.objects) <= 40
        assert len(scene.placements) == len(scene.objects)

    def test_types_pickupable(self, scene):
        for o in scene.objects:
            assert o.object_type in PICKUPABLE_TYPES

    def test_rest_on_a_support(self, scene):
        surfaces = scene.surfaces()
        for o, pl in zip(scene.objects, scene.placements, strict=True):
            bottom = pl.position[2] - o.half_extents[2]
            if pl.support == "floor":
                assert abs(bottom) < TOL, (o.name, bottom)
                continue
            mine = [s for s in surfaces if s.owner == pl.support]
            assert mine, f"{o.name} rests on unknown support {pl.support!r}"
            x, y = pl.position[:2]
            assert any(
                abs(bottom - s.z) < TOL
                and s.x0 - TOL <= x <= s.x1 + TOL
                and s.y0 - TOL <= y <= s.y1 + TOL
                for s in mine
            ), (o.name, pl)

    def test_fits_under_the_board_above(self, scene):
        surfaces = scene.surfaces()
        for o, pl in zip(scene.objects, scene.placements, strict=True):
            if pl.support == "floor":
                continue
            bottom = pl.position[2] - o.half_extents[2]
            s = next(s for s in surfaces if s.owner == pl.support and abs(s.z - bottom) < TOL)
            assert 2 * o.half_extents[2] <= s.clear_height + TOL, o.name

    def test_floor_objects_clear_of_furniture(self, scene):
        for o, pl in zip(scene.objects, scene.placements, strict=True):
            if pl.support != "floor":
                continue
            reach = math.hypot(o.half_extents[0], o.half_extents[1])
            x, y = pl.position[:2]
            disk_box = (x - reach, y - reach, x + reach, y + reach)
            assert _inside(disk_box, (0, 0, scene.width, scene.depth)), o.name
            for f in scene.furniture:
                assert _overlap_area(disk_box, f.footprint()) < 1e-9, (o.name, f.name)

    def test_objects_do_not_interpenetrate(self, scene):
        """Bounding cylinders (xy reach disk, z extent) of two objects never intersect."""
        items = list(zip(scene.objects, scene.placements, strict=True))
        for a in range(len(items)):
            oa, pa = items[a]
            ra = math.hypot(*oa.half_extents[:2])
            for b in range(a + 1, len(items)):
                ob, pb = items[b]
                rb = math.hypot(*ob.half_extents[:2])
                apart = math.dist(pa.position[:2], pb.position[:2]) >= ra + rb - TOL
                za = (pa.position[2] - oa.half_extents[2], pa.position[2] + oa.half_extents[2])
                zb = (pb.position[2] - ob.half_extents[2], pb.position[2] + ob.half_extents[2])
                stacked = za[1] <= zb[0] + TOL or zb[1] <= za[0] + TOL
                assert apart or stacked, (oa.name, ob.name)

    def test_instance_names_follow_type(self, scene):
        counts = Counter()
        for o in scene.objects:
            assert o.name == f"{o.object_type}_{counts[o.object_type]}"
            counts[o.object_type] += 1

    def test_scale_and_colour(self, scene):
        for o in scene.objects:
            assert 0.85 - TOL <= o.scale <= 1.15 + TOL
            assert len(o.color) == 4 and all(0.0 <= c <= 1.0 for c in o.color)
            assert all(h > 0 for h in o.half_extents)


class TestCatalogue:
    def test_class_table(self):
        assert CLASSES[0] == "structure"
        assert len(CLASSES) == len(set(CLASSES))
        assert len(OPENABLE_TYPES) >= 5
        assert len(PICKUPABLE_TYPES) >= 30
        assert set(OBJECT_MODELS) == set(PICKUPABLE_TYPES)
        assert set(FURNITURE_MODELS) == set(FURNITURE_TYPES) | set(OPENABLE_TYPES)

    @pytest.mark.parametrize("room_type", ROOM_TYPES)
    def test_plan_has_five_furniture_types(self, room_type):
        types = {t for t, *_ in ROOM_PLANS[room_type]["furniture"]}
        assert len(types) >= 5
        assert types <= set(FURNITURE_TYPES) | set(OPENABLE_TYPES)

    @pytest.mark.parametrize("room_type", ROOM_TYPES)
    def test_plan_objects_are_pickupable(self, room_type):
        assert set(ROOM_PLANS[room_type]["objects"].split()) <= set(PICKUPABLE_TYPES)

    @pytest.mark.parametrize("room_type", ROOM_TYPES)
    def test_sampled_rooms_use_five_furniture_types(self, room_type):
        types = {f.object_type for seed in range(10) for f in make_scene(room_type, seed).furniture}
        assert len(types) >= 5, types

    def test_openables_used_across_rooms(self):
        types = {f.object_type for r, s in CASES for f in make_scene(r, s).openables()}
        assert len(types) >= 5, types

    def test_duplicates_in_at_least_a_fifth_of_rooms(self):
        with_duplicates = [
            any(n >= 2 for n in Counter(o.object_type for o in make_scene(r, s).objects).values())
            for r, s in CASES
        ]
        assert np.mean(with_duplicates) >= 0.2


class TestDeterminism:
    def test_same_seed_same_scene(self):
        first = make_scene("kitchen", 4)
        layout._make_scene_cached.cache_clear()
        again = make_scene("kitchen", 4)
        assert first is not again
        assert first == again

    def test_different_seeds_differ(self):
        a, b = make_scene("bedroom", 1), make_scene("bedroom", 2)
        assert (a.width, a.depth, a.placements) != (b.width, b.depth, b.placements)

    def test_numpy_integer_seed(self):
        assert make_scene("bathroom", np.int64(3)) == make_scene("bathroom", 3)


class TestBadInput:
    def test_unknown_room_type(self):
        with pytest.raises(ValueError) as err:
            make_scene("garage", 0)
        for name in ROOM_TYPES:
            assert name in str(err.value)

    @pytest.mark.parametrize("seed", [-1, -100])
    def test_negative_seed(self, seed):
        with pytest.raises(ValueError, match="seed"):
            make_scene("kitchen", seed)

    def test_fractional_seed(self):
        with pytest.raises(ValueError, match="seed"):
            make_scene("kitchen", 1.5)
