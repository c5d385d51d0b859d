"""What an episode's shuffle changed, in the agent's frame: for scoring and oracle ablations.

Ground truth only: these functions read a benchmark task's hidden state, so
they serve the evaluation (precision and recall of detected disagreements)
and the privileged ablations (``search=oracle``), never the method itself.
"""

from __future__ import annotations

import math

import numpy as np

from envs.sim.world import AgentPose
from mass_rl.rearrange import GroundTruthChange, GroundTruthOpenable

__all__ = ["ground_truth_changes", "ground_truth_openables", "start_frame", "to_agent_frame"]


def start_frame(task) -> tuple[float, float, float]:
    """World ``(x, y, yaw)`` of the frame agent poses and maps are relative to (the start pose).

    A relative point ``p`` is at ``(x, y) + R(yaw) p`` in the world (ground truth).
    """
    start = AgentPose(*task.start_cell, task.start_yaw_index)
    eye = start.eye()
    return float(eye[0]), float(eye[1]), start.yaw


def to_agent_frame(task, points: np.ndarray) -> np.ndarray:
    """World points ``(N, 3)`` to the frame of the agent's start pose (z unchanged).

    The frame of the observation ``pose``: origin at the start cell, x along
    the start heading, y to its left.

    Examples:
        >>> from envs import split_tasks
        >>> task = split_tasks("val")[0].make()
        >>> start = AgentPose(*task.start_cell, task.start_yaw_index).eye()
        >>> to_agent_frame(task, start[None])[0, :2].round(6).tolist()
        [0.0, 0.0]
    """
    x0, y0, yaw = start_frame(task)
    delta = np.asarray(points, dtype=float).reshape(-1, 3) - [x0, y0, 0.0]
    c, s = math.cos(yaw), math.sin(yaw)
    x, y = c * delta[:, 0] + s * delta[:, 1], -s * delta[:, 0] + c * delta[:, 1]
    return np.stack([x, y, delta[:, 2]], 1)


def ground_truth_changes(task) -> list[GroundTruthChange]:
    """The task's moved pickupables: where each belongs and where the unshuffle starts it.

    Examples:
        >>> from envs import split_tasks
        >>> task = split_tasks("val")[0].make()
        >>> len(ground_truth_changes(task)) == len(task.moved)
        True
    """
    scene = task.scene
    moved = set(task.moved)
    rows = [k for k, spec in enumerate(scene.objects) if spec.name in moved]
    goal = to_agent_frame(task, np.array([task.goal_placements[k].position for k in rows]))
    start = to_agent_frame(task, np.array([task.start_placements[k].position for k in rows]))
    return [
        GroundTruthChange(scene.objects[k].object_type, tuple(g), tuple(s))
        for k, g, s in zip(rows, goal, start, strict=True)
    ]


def ground_truth_openables(task) -> list[GroundTruthOpenable]:
    """The task's openables whose openness the unshuffle changed, at their bodies' centres."""
    opened = set(task.opened)
    specs = [f for f in task.scene.furniture if f.name in opened]
    centres = [(f.x, f.y, f.z + f.model.height / 2) for f in specs]
    points = to_agent_frame(task, np.array(centres).reshape(-1, 3))
    return [
        GroundTruthOpenable(f.name, f.object_type, tuple(p))
        for f, p in zip(specs, points, strict=True)
    ]
