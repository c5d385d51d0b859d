"""Load a :class:`~envs.scenes.layout.SceneSpec` into a pybullet client.

Every entity becomes one fixed-base multibody; an openable's moving part is
its link 0. Bodies carry collision shapes equal to their visual primitives,
used for ray tests (visibility, where a dropped object lands), never for
dynamics: the benchmark never steps the physics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from envs.classes import CLASS_INDEX
from envs.scenes.layout import SceneSpec
from envs.scenes.parts import Part

__all__ = ["BuiltScene", "build_scene", "HIDDEN_POSITION"]

HIDDEN_POSITION = (0.0, 0.0, -50.0)  # where a held object's body waits, out of every view
WALL_THICKNESS = 0.1


@dataclass
class BuiltScene:
    """Handles to a scene loaded in a pybullet client.

    Args:
        client: the pybullet physics client id.
        scene: the spec it was built from.
        structure_ids: floor, ceiling and wall bodies.
        furniture_ids: body id per furniture/openable name.
        object_ids: body id per pickupable name.
        class_lut: class index per ``segmentation value + 1`` (0 for no hit).
        body_names: entity name per body id.
    """

    client: int
    scene: SceneSpec
    structure_ids: list[int]
    furniture_ids: dict[str, int]
    object_ids: dict[str, int]
    class_lut: np.ndarray
    body_names: list[str]


def _shape_kwargs(parts: tuple[Part, ...]) -> dict:
    kinds = {"box": p.GEOM_BOX, "cylinder": p.GEOM_CYLINDER, "sphere": p.GEOM_SPHERE}
    kwargs = {"shapeTypes": [], "radii": [], "halfExtents": [], "lengths": []}
    for part in parts:
        kwargs["shapeTypes"].append(kinds[part.shape])
        kwargs["halfExtents"].append(list(part.size) if part.shape == "box" else [0.0, 0.0, 0.0])
        kwargs["radii"].append(part.size[0] if part.shape != "box" else 0.0)
        kwargs["lengths"].append(2 * part.size[1] if part.shape == "cylinder" else 0.0)
    return kwargs


def _shapes(parts: tuple[Part, ...], client: int) -> tuple[int, int]:
    kwargs = _shape_kwargs(parts)
    positions = [list(part.offset) for part in parts]
    orientations = [list(part.orientation) for part in parts]
    collision = p.createCollisionShapeArray(
        **kwargs,
        collisionFramePositions=positions,
        collisionFrameOrientations=orientations,
        physicsClientId=client,
    )
    visual = p.createVisualShapeArray(
        **kwargs,
        visualFramePositions=positions,
        visualFrameOrientations=orientations,
        rgbaColors=[list(part.color) for part in parts],
        physicsClientId=client,
    )
    return collision, visual


def _yaw_quaternion(yaw: float) -> list[float]:
    return Rotation.from_euler("z", yaw).as_quat().tolist()


def _structure(scene: SceneSpec, client: int) -> list[int]:
    from envs.scenes.parts import box

    w, d, h, t = scene.width, scene.depth, scene.wall_height, WALL_THICKNESS
    pieces = [
        (box(w / 2 + t, d / 2 + t, t / 2, color=scene.floor_color), (w / 2, d / 2, -t / 2)),
        (box(w / 2 + t, d / 2 + t, t / 2, color=(0.95, 0.95, 0.95, 1)), (w / 2, d / 2, h + t / 2)),
        (box(w / 2 + t, t / 2, h / 2, color=scene.wall_colors[0]), (w / 2, -t / 2, h / 2)),
        (box(w / 2 + t, t / 2, h / 2, color=scene.wall_colors[1]), (w / 2, d + t / 2, h / 2)),
        (box(t / 2, d / 2 + t, h / 2, color=scene.wall_colors[2]), (-t / 2, d / 2, h / 2)),
        (box(t / 2, d / 2 + t, h / 2, color=scene.wall_colors[3]), (w + t / 2, d / 2, h / 2)),
    ]
    ids = []
    for part, position in pieces:
        collision, visual = _shapes((part,), client)
        ids.append(
            p.createMultiBody(0, collision, visual, basePosition=position, physicsClientId=client)
        )
    return ids


def _furniture_body(f, client: int) -> int:
    collision, visual = _shapes(f.model.parts, client)
    kwargs = {}
    art = f.model.articulation
    if art is not None:
        link_collision, link_visual = _shapes(art.parts, client)
        joint = p.JOINT_REVOLUTE if art.joint == "revolute" else p.JOINT_PRISMATIC
        kwargs = dict(
            linkMasses=[1.0],
            linkCollisionShapeIndices=[link_collision],
            linkVisualShapeIndices=[link_visual],
            linkPositions=[list(art.origin)],
            linkOrientations=[[0, 0, 0, 1]],
            linkInertialFramePositions=[[0, 0, 0]],
            linkInertialFrameOrientations=[[0, 0, 0, 1]],
            linkParentIndices=[0],
            linkJointTypes=[joint],
            linkJointAxis=[list(art.axis)],
        )
    return p.createMultiBody(
        0,
        collision,
        visual,
        basePosition=[f.x, f.y, f.z],
        baseOrientation=_yaw_quaternion(f.yaw),
        physicsClientId=client,
        **kwargs,
    )


def build_scene(scene: SceneSpec, client: int) -> BuiltScene:
    """Reset ``client`` and load ``scene`` in its goal state.

    Args:
        scene: the room to build.
        client: a pybullet client id (``p.connect(p.DIRECT)``).

    Returns:
        The :class:`BuiltScene` handles.

    Examples:
        >>> import pybullet as p
        >>> from envs.scenes.layout import make_scene
        >>> client = p.connect(p.DIRECT)
        >>> built = build_scene(make_scene("bathroom", 0), client)
        >>> len(built.structure_ids)
        6
    """
    p.resetSimulation(physicsClientId=client)
    structure = _structure(scene, client)
    names = ["structure"] * len(structure)
    classes = [CLASS_INDEX["structure"]] * len(structure)
    furniture = {}
    for f in scene.furniture:
        furniture[f.name] = _furniture_body(f, client)
        names.append(f.name)
        classes.append(CLASS_INDEX[f.object_type])
    objects = {}
    for spec, placement in zip(scene.objects, scene.placements, strict=True):
        collision, visual = _shapes(spec.parts, client)
        objects[spec.name] = p.createMultiBody(
            0,
            collision,
            visual,
            basePosition=placement.position,
            baseOrientation=placement.quaternion(),
            physicsClientId=client,
        )
        names.append(spec.name)
        classes.append(CLASS_INDEX[spec.object_type])
    built = BuiltScene(
        client, scene, structure, furniture, objects, np.array([0, *classes], np.int64), names
    )
    for f in scene.openables():
        set_openness(built, f.name, scene.openness[f.name])
    return built


def set_openness(built: BuiltScene, name: str, openness: float) -> None:
    """Move an openable's joint to ``openness`` in ``[0, 1]``."""
    spec = next(f for f in built.scene.furniture if f.name == name)
    joint = openness * spec.model.articulation.joint_range
    p.resetJointState(built.furniture_ids[name], 0, joint, physicsClientId=built.client)
