"""The privileged greedy expert (RoomR's ``GreedyUnshuffleExpert``, on our grid).

It reads ground truth, so it is for proving tasks solvable, for labels and
for ablations, never for agents under evaluation. Walkthrough: look at the
goal place of every object that will change, then ``done``. Unshuffle: while
something is out of place, walk to a pose from which it is interactable, pick
it up (or open it), walk to a pose from which its goal is visible and
snap-drop it; each object is tried a bounded number of times.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from envs import metrics as M
from envs.sim.core import RearrangeSim
from envs.sim.world import AgentPose

__all__ = ["GreedyExpert", "grid_path_actions", "plan_actions"]

MAX_TRIES = 3
HEADINGS = ((1, 0), (0, 1), (-1, 0), (0, -1))
RELATIVE_MOVES = ("move_ahead", "move_left", "move_back", "move_right")


class GreedyExpert:
    """A privileged agent that solves the task from ground truth.

    Args:
        sim: the simulator it reads ground truth from (built with any
            ``privileged`` setting: the expert reads the world directly).

    Examples:
        >>> from envs import RearrangeSim, make_task
        >>> sim = RearrangeSim(width=64, height=64)
        >>> obs = sim.reset(make_task("bathroom", 20, 0))
        >>> expert = GreedyExpert(sim)
        >>> expert.reset(obs)
        >>> isinstance(expert.act(obs), int)
        True
    """

    privileged = True

    def __init__(self, sim: RearrangeSim):
        self.sim = sim
        self._plan: deque[str] = deque()
        self._tries: dict[str, int] = {}
        self._walkthrough_targets: list[int] = []

    def reset(self, obs: dict) -> None:
        """Start a new episode."""
        del obs
        self._plan.clear()
        self._tries = {}
        task = self.sim.task
        names = [o.name for o in self.sim.world.objects]
        self._walkthrough_targets = [names.index(n) for n in task.moved]
        self._phase = 0

    def act(self, obs: dict) -> int:
        """The next action index."""
        if int(obs["phase"]) != self._phase:
            self._phase = int(obs["phase"])
            self._plan.clear()
        if not self._plan:
            self._plan.extend(
                self._walkthrough_plan() if self._phase == 0 else self._unshuffle_plan()
            )
        return self.sim.action_names.index(self._plan.popleft())

    # -- planning ------------------------------------------------------------------------------
    def _walkthrough_plan(self) -> list[str]:
        world = self.sim.world
        while self._walkthrough_targets:
            k = self._walkthrough_targets.pop(0)
            plan = self._plan_to(
                world.interactable_poses(
                    world.sample_points(k), self._reachable(), target=world.body_of_object(k)
                )
            )
            if plan:  # an empty plan: the agent already looks at it
                return plan
        return ["done"]

    def _unshuffle_plan(self) -> list[str]:
        world = self.sim.world
        if world.held is not None:
            return self._place_plan(world.held)
        target = self._next_target()
        if target is None:
            return ["done"]
        kind, k, name = target
        self._tries[name] = self._tries.get(name, 0) + 1
        if kind == "object":
            poses = world.interactable_poses(
                world.sample_points(k), self._reachable(), target=world.body_of_object(k)
            )
            poses = self._unambiguous(k, poses)
            action = f"pickup_{world.objects[k].object_type}"
        else:
            poses = world.interactable_poses(
                world.openable_points(k),
                self._reachable(),
                target=world.body_of_openable(k),
                distance="nearest",
            )
            action = f"open_by_type_{world.openables[k].object_type}"
        plan = self._plan_to(poses)
        return (plan + [action]) if plan is not None else self._unshuffle_plan()

    def _place_plan(self, k: int) -> list[str]:
        world = self.sim.world
        goal = self.sim.task.goal_placements[k]
        name = world.objects[k].name
        self._tries[f"drop:{name}"] = self._tries.get(f"drop:{name}", 0) + 1
        if self._tries[f"drop:{name}"] > MAX_TRIES:
            return ["drop_held_object_with_snap"]
        plan = self._plan_to(
            world.interactable_poses(world.sample_points(k, goal), self._reachable(), target=None)
        )
        return (plan or []) + ["drop_held_object_with_snap"]

    def _next_target(self) -> tuple[str, int, str] | None:
        """The cheapest object still out of place: fewest tries, then nearest."""
        world, task = self.sim.world, self.sim.task
        agent = self.sim.agent
        candidates = []
        for k, (goal, now) in enumerate(zip(task.goal_poses, world.poses(), strict=False)):
            if M.poses_equal(goal, now) or self._tries.get(goal.name, 0) >= MAX_TRIES:
                continue
            kind = "object" if goal.pickupable else "openable"
            index = k if goal.pickupable else k - len(world.objects)
            x, y = now.position[:2]
            cost = abs(x - (agent.i + 0.5) * 0.25) + abs(y - (agent.j + 0.5) * 0.25)
            candidates.append(
                (self._tries.get(goal.name, 0), kind != "openable", cost, kind, index, goal.name)
            )
        if not candidates:
            return None
        best = min(candidates)
        return best[3], best[4], best[5]

    def _unambiguous(self, k: int, poses: list[AgentPose]) -> list[AgentPose]:
        """Prefer poses from which the target is the nearest instance of its type."""
        world = self.sim.world
        same = [
            m
            for m, o in enumerate(world.objects)
            if o.object_type == world.objects[k].object_type and m != k
        ]
        if not same:
            return poses
        others = np.array([world.placements[m].position for m in same])
        target = np.asarray(world.placements[k].position)
        good = [
            p
            for p in poses
            if np.linalg.norm(target - p.eye()) < np.linalg.norm(others - p.eye(), axis=1).min()
        ]
        return good or poses

    def _reachable(self) -> np.ndarray:
        agent = self.sim.agent
        return self.sim.world.reachable(agent.i, agent.j)

    def _plan_to(self, poses: list[AgentPose]) -> list[str] | None:
        return plan_actions(self.sim.world.free, self.sim.agent, poses)


def plan_actions(free: np.ndarray, agent: AgentPose, poses: list[AgentPose]) -> list[str] | None:
    """Actions from ``agent`` to the cheapest of ``poses`` on the free grid (ground truth).

    Args:
        free: the navigable cells (``World.free``).
        agent: the current pose.
        poses: candidate end poses.

    Returns:
        Action names (moves, then turns, looks and stand/crouch), or ``None``
        when no pose is given or reachable.
    """
    if not poses:
        return None
    distances, predecessors, index = _grid_search(free, (agent.i, agent.j))
    best, best_cost = None, np.inf
    for pose in poses:
        d = distances[index[pose.i, pose.j]] if index[pose.i, pose.j] >= 0 else np.inf
        turns = min((pose.yaw_index - agent.yaw_index) % 4, (agent.yaw_index - pose.yaw_index) % 4)
        cost = (
            d
            + turns
            + abs(pose.pitch_index - agent.pitch_index)
            + (pose.standing != agent.standing)
        )
        if cost < best_cost:
            best, best_cost = pose, cost
    if best is None:
        return None
    cells = _unroll(predecessors, index, (agent.i, agent.j), (best.i, best.j))
    return grid_path_actions(agent, cells, best)


def _grid_search(free: np.ndarray, start: tuple[int, int]):
    """Unweighted shortest paths over free cells (scipy csgraph BFS)."""
    index = np.full(free.shape, -1, np.int64)
    cells = np.argwhere(free)
    index[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
    rows, cols = [], []
    for di, dj in ((1, 0), (0, 1)):
        a = cells
        b = cells + (di, dj)
        ok = (b[:, 0] < free.shape[0]) & (b[:, 1] < free.shape[1])
        a, b = a[ok], b[ok]
        ok = free[b[:, 0], b[:, 1]]
        rows += list(index[a[ok, 0], a[ok, 1]])
        cols += list(index[b[ok, 0], b[ok, 1]])
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(cells), len(cells)))
    distances, predecessors = shortest_path(
        graph, directed=False, unweighted=True, indices=index[start], return_predecessors=True
    )
    return distances, predecessors, index


def _unroll(predecessors, index, start, goal) -> list[tuple[int, int]]:
    lookup = {int(index[i, j]): (int(i), int(j)) for i, j in np.argwhere(index >= 0)}
    node, path = int(index[goal]), []
    while node != int(index[start]) and node >= 0:
        path.append(lookup[node])
        node = int(predecessors[node])
    return path[::-1]


def grid_path_actions(agent: AgentPose, cells: list[tuple[int, int]], goal: AgentPose) -> list[str]:
    """RoomR actions that walk ``cells`` (adjacent, in order) then face ``goal``'s view.

    Moves need no turning: the four move actions cover the four neighbours
    whatever the heading.

    Args:
        agent: the current pose.
        cells: the path, excluding the agent's cell.
        goal: the pose to end in (its heading, pitch and standing are used).

    Returns:
        Action names.
    """
    actions = []
    i, j = agent.i, agent.j
    for ni, nj in cells:
        heading = HEADINGS.index((ni - i, nj - j))
        actions.append(RELATIVE_MOVES[(heading - agent.yaw_index) % 4])
        i, j = ni, nj
    left = (goal.yaw_index - agent.yaw_index) % 4
    actions += ["rotate_left"] * left if left <= 2 else ["rotate_right"] * (4 - left)
    delta = goal.pitch_index - agent.pitch_index
    actions += ["look_down"] * delta if delta > 0 else ["look_up"] * -delta
    if goal.standing != agent.standing:
        actions.append("stand" if goal.standing else "crouch")
    return actions
