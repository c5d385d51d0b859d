"""The two-phase rearrangement simulator core."""

from envs.sim.actions import ACTION_INDEX, ACTIONS, action_index
from envs.sim.camera import Camera
from envs.sim.core import MAX_OBJECTS, MAX_OPENABLES, ObservationField, RearrangeSim
from envs.sim.world import AgentPose, World

__all__ = [
    "ACTIONS",
    "ACTION_INDEX",
    "MAX_OBJECTS",
    "MAX_OPENABLES",
    "AgentPose",
    "ObservationField",
    "Camera",
    "RearrangeSim",
    "World",
    "action_index",
]
