"""Procedural rooms: catalogue, layout and the pybullet builder."""

from envs.scenes.builder import BuiltScene, build_scene
from envs.scenes.layout import (
    ROOM_TYPES,
    FurnitureSpec,
    ObjectSpec,
    Placement,
    SceneSpec,
    make_scene,
)

__all__ = [
    "ROOM_TYPES",
    "BuiltScene",
    "FurnitureSpec",
    "ObjectSpec",
    "Placement",
    "SceneSpec",
    "build_scene",
    "make_scene",
]
