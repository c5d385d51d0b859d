"""The pybullet room-rearrangement benchmark (RoomR rules), independent of torchrl."""

from envs.classes import CLASS_INDEX, CLASSES, OPENABLE_TYPES, PICKUPABLE_TYPES
from envs.scenes import ROOM_TYPES, make_scene
from envs.sim import ACTIONS, RearrangeSim
from envs.tasks import SPLITS, Task, TaskKey, make_task, split_tasks

__all__ = [
    "ACTIONS",
    "CLASSES",
    "CLASS_INDEX",
    "OPENABLE_TYPES",
    "PICKUPABLE_TYPES",
    "ROOM_TYPES",
    "SPLITS",
    "RearrangeSim",
    "Task",
    "TaskKey",
    "make_scene",
    "make_task",
    "split_tasks",
]
