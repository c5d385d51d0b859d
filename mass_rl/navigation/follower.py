"""From a plan to RoomR actions, one observation at a time.

:class:`PathFollower` is a small state machine. Each call to
:meth:`PathFollower.act` reads the observation that the previous action
produced: a failed move blocks that edge in the traversability (so the
planner routes around it), the cell stood on is marked free, and then the
next action is chosen: a move along the planned path, then the turns, the
posture change and the pitch changes that the goal asks for. Moves strafe
(``move_left``, ``move_right`` and ``move_back`` are one step, as
``move_ahead``), so walking needs no rotation; the follower turns only to
look down a long stretch of path that the map has not seen yet.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from envs.sim.core import MOVES, STEPS
from mass_rl.navigation.lattice import Cell, LatticePose
from mass_rl.navigation.planner import LatticePath, LatticePlanner
from mass_rl.navigation.viewpoints import Viewpoint

__all__ = ["PathFollower"]

# Move name by quarter turns from the heading (MOVES inverted).
_MOVE_AT = {turns: name for name, turns in MOVES.items()}
# Half the benchmark camera's 90-degree field of view (a hair more: 45 degrees is in view).
_HALF_FOV = math.pi / 4 + 1e-9


class PathFollower:
    """Walk to the nearest reachable goal and take its pose, reporting how it went.

    Call :meth:`set_goals`, then :meth:`act` with every observation until it
    returns ``None``: then :attr:`arrived` or :attr:`unreachable` says why.

    Args:
        planner: plans on the traversability that failed moves update (keep that
            traversability's obstacles current, e.g. from the map at each step).
        pose_key: keyword-only; the observation's pose ``(x, y, z, yaw, pitch)``,
            relative to the episode start.
        success_key: keyword-only; whether the previous action succeeded.
        look_ahead: keyword-only; when the path goes on for at least this
            many cells and the cell that far along is neither seen
            (:meth:`Traversability.is_seen`) nor in the camera's view, turn to
            face it first: the camera sees only ahead, and walking blind
            (strafing, or backwards) into unseen space fails on obstacles the
            map would have shown. Shorter stretches are walked blind (a failed
            move costs a step, a turn one or two); 0 never turns. Default 6
            cells (1.5 m: where a level standing camera starts seeing the floor).

    Raises:
        ValueError: for a negative ``look_ahead``.

    Attributes:
        arrived: the agent stands in a goal's pose.
        unreachable: no goal can be reached (no path, or a turn, look or
            posture change failed).
        steps: actions returned since :meth:`set_goals`.
        target: the goal the agent is heading for (the nearest reachable one),
            ``None`` before the first plan.

    Examples:
        >>> from mass_rl.navigation import LatticePlanner, Traversability
        >>> follower = PathFollower(LatticePlanner(Traversability()))
        >>> follower.set_goals([Viewpoint((-1, 0), yaw_index=1)])
        >>> obs = {"pose": [0.0, 0.0, 1.5, 0.0, 0.0], "action_success": True}
        >>> follower.act(obs)
        'move_back'
        >>> follower.act({**obs, "pose": [-0.25, 0.0, 1.5, 0.0, 0.0]})
        'rotate_left'
        >>> follower.act({**obs, "pose": [-0.25, 0.0, 1.5, 1.5708, 0.0]}), follower.arrived
        (None, True)
    """

    def __init__(
        self,
        planner: LatticePlanner,
        *,
        pose_key: str = "pose",
        success_key: str = "action_success",
        look_ahead: int = 6,
    ):
        if not (isinstance(look_ahead, int) and look_ahead >= 0):
            raise ValueError(f"look_ahead must be a number of cells >= 0, got {look_ahead!r}")
        self.planner = planner
        self.traversability = planner.traversability
        self.pose_key = pose_key
        self.success_key = success_key
        self.look_ahead = look_ahead
        self.reset()

    def reset(self) -> None:
        """Forget the goals and the last action (a new episode)."""
        self._goals: tuple[Viewpoint, ...] = ()
        self._last: tuple[str, LatticePose] | None = None
        self._restart()

    def set_goals(self, goals: Sequence[Viewpoint | Cell]) -> None:
        """Head for the nearest reachable of ``goals`` (viewpoints, or bare cells).

        The outcome of the action before this call is still read at the next
        :meth:`act`, so a failed move is not lost when the goal changes.

        Args:
            goals: viewpoints, e.g. from :func:`~mass_rl.navigation.viewpoints`,
                or cells ``(u, v)``; at a cell listed twice the first counts.

        Raises:
            ValueError: for no goals, or a goal that is neither a viewpoint nor a cell.
        """
        views = tuple(g if isinstance(g, Viewpoint) else Viewpoint(tuple(g)) for g in goals)
        if not views:
            raise ValueError("goals must hold at least one Viewpoint or cell (u, v)")
        self._goals = views
        self._restart()

    @property
    def done(self) -> bool:
        """Arrived, or given up as unreachable."""
        return self.arrived or self.unreachable

    def act(self, observation: Mapping) -> str | None:
        """The next action after ``observation``, or ``None`` once done.

        Args:
            observation: holds ``pose_key`` and ``success_key`` (dict or tensordict;
                numpy, torch or plain numbers).

        Returns:
            An action name of ``envs.sim.actions.ACTIONS`` (``action_index`` gives
            its index), or ``None`` when :attr:`done`.

        Raises:
            RuntimeError: before :meth:`set_goals`.
            ValueError: for a malformed pose or success flag.
        """
        if not self._goals:
            raise RuntimeError("no goals yet; call set_goals(goals) first")
        if self.done:
            return None
        pose = LatticePose.from_pose(observation[self.pose_key], self.planner.lattice)
        if self._last is not None:
            self._learn(_flag(observation[self.success_key], self.success_key))
        self.traversability.mark_visited(pose.cell)
        action = self._next_action(pose)
        if action is not None:
            self.steps += 1
            self._last = (action, pose)
        return action

    # -- internals -------------------------------------------------------------------------------
    def _restart(self) -> None:
        self.arrived = False
        self.unreachable = False
        self.steps = 0
        self.target: Viewpoint | None = None

    def _learn(self, success: bool) -> None:
        """Take in the outcome of the last action."""
        action, before = self._last
        self._last = None
        if success:
            return
        if action in MOVES:
            self.traversability.mark_blocked(before.cell, _moved(before, action))
        else:  # rotations never fail; a failed look or posture change cannot be planned around
            self.unreachable = True

    def _next_action(self, pose: LatticePose) -> str | None:
        if self.unreachable:
            return None
        path = self.planner.plan(pose.cell, [goal.cell for goal in self._goals])
        if path is None:
            self.unreachable = True
            return None
        self.target = self._goals[path.goal]
        if path.length:
            return self._step_along(pose, path)
        action = _adjust(pose, self.target)
        self.arrived = action is None
        return action

    def _step_along(self, pose: LatticePose, path: LatticePath) -> str:
        """The move to the path's next cell, or a turn to look at the stretch ahead."""
        if self.look_ahead and path.length >= self.look_ahead:
            probe = path.cells[self.look_ahead]
            bearing = math.atan2(probe[1] - pose.cell[1], probe[0] - pose.cell[0])
            off_view = abs(math.remainder(bearing - pose.yaw_index * math.pi / 2, 2 * math.pi))
            if off_view > _HALF_FOV and not self.traversability.is_seen(probe):
                return _turn(pose.yaw_index, round(bearing / (math.pi / 2)) % 4)
        cell = path.cells[1]
        direction = STEPS.index((cell[0] - pose.cell[0], cell[1] - pose.cell[1]))
        return _MOVE_AT[(direction - pose.yaw_index) % 4]


def _moved(pose: LatticePose, move: str) -> Cell:
    """The cell ``move`` goes to from ``pose``."""
    du, dv = STEPS[(pose.yaw_index + MOVES[move]) % 4]
    return pose.cell[0] + du, pose.cell[1] + dv


def _turn(yaw_index: int, goal_yaw_index: int) -> str:
    """The rotation towards ``goal_yaw_index``; half a turn goes left."""
    # rotate_left adds a quarter turn (counter-clockwise), rotate_right takes one away.
    return "rotate_right" if (goal_yaw_index - yaw_index) % 4 == 3 else "rotate_left"


def _adjust(pose: LatticePose, goal: Viewpoint) -> str | None:
    """The next turn, posture or pitch change towards ``goal``'s pose; ``None`` if it holds."""
    if goal.yaw_index is not None and goal.yaw_index != pose.yaw_index:
        return _turn(pose.yaw_index, goal.yaw_index)
    if goal.standing is not None and goal.standing != pose.standing:
        return "stand" if goal.standing else "crouch"
    if goal.pitch_index is not None and goal.pitch_index != pose.pitch_index:
        return "look_down" if goal.pitch_index > pose.pitch_index else "look_up"
    return None


def _flag(value, key: str) -> bool:
    flag = np.asarray(value)
    if flag.size != 1:
        raise ValueError(f"observation[{key!r}] must be one flag, got shape {flag.shape}")
    return bool(flag.reshape(()))
