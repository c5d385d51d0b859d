"""viewpoints() against a brute-force search with the simulator's camera, and Viewpoint."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch

from envs.sim.camera import Camera
from envs.sim.world import CAMERA_HEIGHTS, PITCHES, VISIBILITY_DISTANCE
from mass_rl.mapping import SemanticVoxelMap
from mass_rl.navigation import LatticePose, Viewpoint, in_sight, viewpoints

CAMERA = Camera(224, 224, 90.0)  # the benchmark camera


def eye(cell, standing: bool) -> np.ndarray:
    return np.array([cell[0] * 0.25, cell[1] * 0.25, CAMERA_HEIGHTS[standing]])


def off_centre(point, cell, standing, yaw_index, pitch_index) -> float:
    """Pixels from the image centre, or inf when out of view or out of reach."""
    e = eye(cell, standing)
    yaw, pitch = yaw_index * math.pi / 2, PITCHES[pitch_index]
    points = np.asarray(point, dtype=float)[None]
    if np.linalg.norm(points[0] - e) > VISIBILITY_DISTANCE:
        return math.inf
    if not CAMERA.in_view(points, e, yaw, pitch)[0]:
        return math.inf
    u, v, _ = CAMERA.project(points, e, yaw, pitch)[0]
    return math.hypot(u - 111.5, v - 111.5)


def brute_force(point) -> dict:
    """Per cell: ``{standing: min pixels off centre}`` over every heading and pitch."""
    best = {}
    for cell in itertools.product(range(-12, 13), repeat=2):
        if math.dist(eye(cell, True)[:2], point[:2]) > VISIBILITY_DISTANCE:
            continue  # out of reach in the plane alone
        for standing in (True, False):
            score = min(off_centre(point, cell, standing, y, p) for y in range(4) for p in range(4))
            if math.isfinite(score):
                best.setdefault(cell, {})[standing] = score
    return best


@pytest.mark.parametrize(
    "point",
    [(1.0, 0.3, 0.8), (-0.6, 1.1, 0.05), (0.4, -0.2, 2.1)],
    ids=["table", "floor", "shelf"],
)
def test_every_cell_that_can_see_the_point_is_listed_with_its_most_central_pose(point):
    expected = brute_force(point)
    views = viewpoints(point)
    assert [v.cell for v in views] == sorted(expected)
    for view in views:
        postures = expected[view.cell]
        assert view.standing == (True in postures), "standing whenever it reaches"
        score = off_centre(point, view.cell, view.standing, view.yaw_index, view.pitch_index)
        assert score == pytest.approx(postures[view.standing], abs=1e-6)


def test_the_pitch_looks_down_at_a_point_on_a_table_and_the_heading_faces_it():
    views = {v.cell: v for v in viewpoints((0.0, 1.0, 0.75))}  # 1 m to the left of the start
    assert views[(0, 0)] == Viewpoint((0, 0), yaw_index=1, pitch_index=2, standing=True)
    assert views[(0, 3)].pitch_index == 3, "0.25 m away: look steeply down"
    assert views[(0, 6)].yaw_index == 3, "from beyond it, turn back"


def test_a_point_on_the_floor_far_from_the_eye_needs_a_crouch():
    views = {v.cell: v for v in viewpoints((1.0, 0.0, 0.05))}
    assert views[(4, 0)].standing, "right above it, standing is close enough"
    assert not views[(0, 0)].standing


def test_a_point_out_of_reach_has_no_viewpoints():
    assert viewpoints((0.0, 0.0, 3.2)) == []
    assert len(viewpoints((0.0, 0.0, 2.5), max_distance=2.0)) > 0


def test_bad_points_and_options_are_refused():
    with pytest.raises(ValueError, match="3 finite numbers"):
        viewpoints((0.0, 0.0))
    with pytest.raises(ValueError, match="positive"):
        viewpoints((0.0, 0.0, 1.0), max_distance=0)
    with pytest.raises(ValueError, match="fov_deg"):
        viewpoints((0.0, 0.0, 1.0), fov_deg=180)


class TestViewpoint:
    def test_unconstrained_fields_accept_any_pose(self):
        goal = Viewpoint((1, 2), pitch_index=3)
        assert goal.satisfied_by(LatticePose((1, 2), 2, 3, False))
        assert not goal.satisfied_by(LatticePose((1, 2), 2, 1, False))
        assert not goal.satisfied_by(LatticePose((1, 3), 2, 3, False))
        assert Viewpoint(np.array([1, 2])).cell == (1, 2)

    @pytest.mark.parametrize(
        "kwargs, match",
        [
            ({"cell": (1.5, 2)}, "two integers"),
            ({"cell": 3}, "two integers"),
            ({"cell": (0, 0), "yaw_index": 4}, "yaw_index"),
            ({"cell": (0, 0), "pitch_index": -1}, "pitch_index"),
        ],
    )
    def test_bad_fields_are_refused(self, kwargs, match):
        with pytest.raises(ValueError, match=match):
            Viewpoint(**kwargs)


class TestInSight:
    @pytest.fixture
    def walled(self):
        """A map that saw a wall across x = 1 m (2 m wide, 0 to 2 m high)."""
        vmap = SemanticVoxelMap()
        k = torch.tensor([[20.0, 0, 19.5], [0, 20, 19.5], [0, 0, 1]])
        vmap.update(torch.ones(40, 40), k, torch.tensor([0.0, 0.0, 1.0, 0.0, 0.0]))
        return vmap

    def test_a_wall_between_the_eye_and_the_point_blocks_the_view(self, walled):
        views = [Viewpoint((0, 0), standing=True), Viewpoint((0, 0), standing=False)]
        assert in_sight(walled, views, (2.0, 0.0, 1.0)).tolist() == [False, False]
        assert in_sight(walled, views, (0.75, 0.0, 1.0)).tolist() == [True, True]

    def test_the_voxels_next_to_the_point_do_not_count(self, walled):
        """A point on the wall's face is seen: its own surface lies within the clearance."""
        on_face = (1.01, 0.0, 1.0)  # in the wall voxels (x in [1.0, 1.05))
        assert in_sight(walled, [Viewpoint((0, 0))], on_face).tolist() == [True]
        assert in_sight(walled, [Viewpoint((0, 0))], on_face, clearance=0.0).tolist() == [False]

    def test_an_empty_map_hides_nothing(self):
        views = [Viewpoint((u, 0)) for u in range(3)]
        assert in_sight(SemanticVoxelMap(), views, (2.0, 1.0, 0.3)).all()
