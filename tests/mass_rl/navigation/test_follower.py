"""PathFollower on a toy lattice world with hand-made obstacles, then on the real simulator."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from envs import RearrangeSim
from envs.sim.actions import ACTIONS
from envs.sim.world import CAMERA_HEIGHTS, PITCHES
from envs.tasks import make_task
from mass_rl.mapping import SemanticVoxelMap, VoxelGrid
from mass_rl.navigation import (
    LatticePlanner,
    LatticePose,
    PathFollower,
    Traversability,
    Viewpoint,
    viewpoints,
)

GRID = VoxelGrid()
HEADINGS = ((1, 0), (0, 1), (-1, 0), (0, -1))  # cell step of each yaw index, counter-clockwise
SIDEWAYS = {"move_ahead": 0, "move_left": 1, "move_back": 2, "move_right": 3}
START = LatticePose((0, 0), 0, 1, True)  # the episode start: level, standing


class ToyWorld:
    """RoomR's actions on the lattice, with hidden blocked cells; observations as the sim's."""

    def __init__(self, blocked=(), pose: LatticePose = START):
        self.blocked = set(blocked)
        self.pose = pose

    def observe(self, success: bool = True) -> dict:
        p = self.pose
        pose = [p.cell[0] * 0.25, p.cell[1] * 0.25, CAMERA_HEIGHTS[p.standing]]
        pose += [math.remainder(p.yaw_index * math.pi / 2, 2 * math.pi), PITCHES[p.pitch_index]]
        return {"pose": torch.tensor(pose), "action_success": torch.tensor([success])}

    def step(self, action: str) -> dict:
        assert action in ACTIONS
        p = self.pose
        if action in SIDEWAYS:
            du, dv = HEADINGS[(p.yaw_index + SIDEWAYS[action]) % 4]
            new = replace(p, cell=(p.cell[0] + du, p.cell[1] + dv))
        elif action.startswith("rotate_"):
            new = replace(p, yaw_index=(p.yaw_index + (1 if action == "rotate_left" else -1)) % 4)
        elif action.startswith("look_"):
            new = replace(p, pitch_index=p.pitch_index + (1 if action == "look_down" else -1))
        else:
            new = replace(p, standing=action == "stand")
        ok = new.cell not in self.blocked and 0 <= new.pitch_index < 4 and new != p
        self.pose = new if ok else p
        return self.observe(ok)


def obstacle_grid(cells) -> np.ndarray:
    """One obstacle voxel right at each cell's point: it blocks that cell and no other."""
    grid = np.zeros(GRID.shape[:2], dtype=bool)
    points = torch.tensor([(u * 0.25 + 0.01, v * 0.25 + 0.01, 0.0) for u, v in cells])
    if len(points):
        i, j, _ = GRID.world_to_index(points).T
        grid[i, j] = True
    return grid


def follower_on(obstacle_cells=(), *, seen_all: bool = True, **options) -> PathFollower:
    """A follower whose map holds obstacles at ``obstacle_cells`` (and, by default, has seen
    everything, so it strafes without looking)."""
    trav = Traversability()
    trav.update(obstacle_grid(obstacle_cells), seen=np.full(GRID.shape[:2], seen_all))
    return PathFollower(LatticePlanner(trav), **options)


def run(follower: PathFollower, world: ToyWorld, limit: int = 100) -> list[str]:
    actions, obs = [], world.observe()
    while (action := follower.act(obs)) is not None:
        actions.append(action)
        obs = world.step(action)
        assert len(actions) < limit
    return actions


def test_a_cell_behind_is_one_move_back():
    follower, world = follower_on(), ToyWorld()
    follower.set_goals([(-1, 0)])
    assert run(follower, world) == ["move_back"]
    assert follower.arrived and not follower.unreachable and follower.steps == 1
    assert world.pose.cell == (-1, 0)


def test_walking_strafes_whatever_the_heading():
    follower, world = follower_on(), ToyWorld(pose=LatticePose((0, 0), 1, 1, True))  # facing +y
    follower.set_goals([(0, -2)])
    assert run(follower, world) == ["move_back", "move_back"]
    follower.set_goals([(1, -2)])
    assert run(follower, world) == ["move_right"]


def test_it_turns_to_face_a_target_point_at_the_end():
    follower, world = follower_on(), ToyWorld()
    point = (0.0, -0.75, 1.5)  # 0.75 m to the right, at eye height
    follower.set_goals(viewpoints(point))
    actions = run(follower, world)
    assert actions == ["rotate_right"], "the start cell sees it once turned"
    assert follower.target.satisfied_by(world.pose) and world.pose.yaw_index == 3


def test_it_looks_down_at_a_point_on_a_table():
    follower, world = follower_on([(4, 0)]), ToyWorld()  # the table's cell is blocked
    follower.set_goals(viewpoints((1.0, 0.0, 0.75)))
    assert run(follower, world) == ["look_down"]
    assert world.pose == LatticePose((0, 0), 0, 2, True)


def test_a_goal_pose_sets_heading_posture_and_pitch():
    follower, world = follower_on(), ToyWorld()
    follower.set_goals([Viewpoint((1, 0), yaw_index=2, pitch_index=3, standing=False)])
    assert run(follower, world) == [
        "move_ahead",
        "rotate_left",
        "rotate_left",
        "crouch",
        "look_down",
        "look_down",
    ]


def test_a_failed_move_blocks_the_edge_and_the_path_goes_round():
    follower, world = follower_on(), ToyWorld(blocked={(2, 0)})  # unknown to the map
    follower.set_goals([(3, 0)])
    actions = run(follower, world)
    assert follower.arrived and world.pose.cell == (3, 0)
    assert actions[:2] == ["move_ahead", "move_ahead"]
    assert follower.traversability.is_blocked((1, 0), (2, 0))
    # 1 + 4 moves round (2, 0) and the failure; one more failure if a path tried (2, 0)
    # from the side (equal-length paths: which one is scipy's choice).
    assert len(actions) in (6, 7)


def test_an_unreachable_goal_is_reported_without_moving():
    ring = [(u, v) for u in range(3, 6) for v in range(-1, 2) if (u, v) != (4, 0)]
    follower, world = follower_on(ring), ToyWorld()
    follower.set_goals([(4, 0)])
    assert run(follower, world) == []
    assert follower.unreachable and not follower.arrived and follower.done
    assert follower.act(world.observe()) is None


def test_a_failed_look_gives_up():
    follower, world = follower_on(), ToyWorld()
    follower.set_goals([Viewpoint((0, 0), pitch_index=3)])
    assert follower.act(world.observe()) == "look_down"
    world.step("look_down")
    assert follower.act(world.observe(success=False)) is None
    assert follower.unreachable


def test_a_long_unseen_stretch_behind_is_looked_at_first():
    follower, world = follower_on(seen_all=False), ToyWorld()
    follower.set_goals([(-8, 0)])
    actions = run(follower, world)
    assert actions == ["rotate_left", "rotate_left"] + ["move_ahead"] * 8
    blind, world = follower_on(seen_all=False, look_ahead=0), ToyWorld()
    blind.set_goals([(-8, 0)])
    assert run(blind, world) == ["move_back"] * 8
    short, world = follower_on(seen_all=False), ToyWorld()
    short.set_goals([(-3, 0)])
    assert run(short, world) == ["move_back"] * 3, "short stretches are walked blind"


def test_a_new_goal_still_learns_from_the_last_move():
    follower, world = follower_on(), ToyWorld(blocked={(1, 0)})
    follower.set_goals([(2, 0)])
    assert follower.act(world.observe()) == "move_ahead"
    obs = world.step("move_ahead")  # fails
    follower.set_goals([(1, 0)])
    assert follower.steps == 0
    assert follower.act(obs) != "move_ahead"
    assert follower.traversability.is_blocked((0, 0), (1, 0))


def test_misuse_is_refused():
    follower, world = follower_on(), ToyWorld()
    with pytest.raises(RuntimeError, match="set_goals"):
        follower.act(world.observe())
    with pytest.raises(ValueError, match="at least one"):
        follower.set_goals([])
    follower.set_goals([(2, 0)])
    follower.act(world.observe())
    with pytest.raises(ValueError, match="one flag"):
        follower.act({**world.step("move_ahead"), "action_success": torch.ones(2, dtype=bool)})
    with pytest.raises(ValueError, match="look_ahead"):
        PathFollower(follower.planner, look_ahead=-1)


# -- the real simulator --------------------------------------------------------------------------
def relative_cell(task, i: int, j: int) -> tuple[int, int]:
    """A world grid cell in the lattice of the start pose (privileged geometry: tests only)."""
    k = task.start_yaw_index
    c, s = round(math.cos(k * math.pi / 2)), round(math.sin(k * math.pi / 2))
    di, dj = i - task.start_cell[0], j - task.start_cell[1]
    return c * di + s * dj, -s * di + c * dj


def true_distances(sim) -> np.ndarray:
    """Shortest move counts from the start on the simulator's own free grid (privileged)."""
    true = Traversability()
    reachable = sim.world.reachable(*sim.task.start_cell)
    free = {relative_cell(sim.task, i, j) for i, j in np.argwhere(reachable)}
    cells = (true.lattice.cell(n) for n in range(true.lattice.num_nodes))
    true.update(obstacle_grid([c for c in cells if c not in free]))
    return LatticePlanner(true).distances([(0, 0)])


def test_it_reaches_a_cell_metres_away_in_the_simulator_mapping_as_it_goes():
    sim = RearrangeSim(width=64, height=64)
    try:
        obs = sim.reset(make_task("kitchen", 0, 0))
        trav = Traversability()
        distances = true_distances(sim)
        # The first cell (in sorted order) 10 to 14 moves away: behind the agent, out of view.
        far = np.argwhere((distances >= 10) & (distances <= 14))[0]
        goal = (int(far[0]) - trav.lattice.origin[0], int(far[1]) - trav.lattice.origin[1])
        shortest = int(distances[tuple(far)])
        vmap = SemanticVoxelMap(num_classes=1)
        follower = PathFollower(LatticePlanner(trav))
        follower.set_goals([goal])
        everything = (GRID.lower[2], GRID.upper[2])
        while True:
            vmap.update(obs["depth"], obs["intrinsics"], obs["pose"])
            trav.update(vmap.obstacles(), seen=vmap.obstacles(z_range=everything))
            action = follower.act(obs)
            if action is None or follower.steps > 3 * shortest:
                break
            obs, _, _, _ = sim.step(action)
        assert follower.arrived, f"steps {follower.steps}, at {obs['pose'][:2]}, goal {goal}"
        np.testing.assert_allclose(obs["pose"][:2], np.array(goal) * 0.25, atol=1e-5)
        assert shortest <= follower.steps <= shortest + 3
    finally:
        sim.close()
