"""Navigation on the 0.25 m lattice: traversability from the map, shortest paths, actions.

The pieces, one role each: :class:`Lattice` (cells, positions, node numbers),
:class:`Traversability` (free cells from an obstacle grid, failed moves and
visited cells), :class:`LatticePlanner` (cached multi-goal Dijkstra),
:func:`viewpoints` (the poses that see a point within reach) and
:class:`PathFollower` (observations in, RoomR actions out). Everything reads
observations only: the pose, ``action_success`` and depth-built maps.

Examples:
    >>> import torch
    >>> from mass_rl.navigation import LatticePlanner, PathFollower, Traversability
    >>> trav = Traversability()
    >>> wall = torch.zeros(320, 320, dtype=torch.bool)
    >>> wall[165, 150:175] = True  # 0.25 m ahead, y from -0.5 to 0.75 m: go round on the right
    >>> trav.update(wall)
    True
    >>> follower = PathFollower(LatticePlanner(trav))
    >>> follower.set_goals([(2, 0)])
    >>> follower.act({"pose": [0.0, 0.0, 1.5, 0.0, 0.0], "action_success": True})
    'move_right'
"""

from __future__ import annotations

from mass_rl.navigation.follower import PathFollower
from mass_rl.navigation.lattice import Cell, Lattice, LatticePose
from mass_rl.navigation.planner import LatticePath, LatticePlanner
from mass_rl.navigation.traversability import Traversability
from mass_rl.navigation.viewpoints import Viewpoint, in_sight, viewpoints

__all__ = [
    "Cell",
    "Lattice",
    "LatticePath",
    "LatticePlanner",
    "LatticePose",
    "PathFollower",
    "Traversability",
    "Viewpoint",
    "in_sight",
    "viewpoints",
]
