"""The scored state of one object: what metrics compare between two moments.

Pickupable objects carry an oriented bounding box (OBB); non-pickupable
openables carry only an openness, as in RoomR, where static objects have no
OBB.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["ObjectPose", "obb_corners"]


@dataclass(frozen=True)
class ObjectPose:
    """One object's pose at one moment.

    Args:
        name: unique instance name in the scene, e.g. ``"mug_2"``; poses are
            matched by name.
        object_type: the class name (a key of ``envs.CLASS_INDEX``).
        position: OBB centre in the world frame, metres, shape ``(3,)``.
        rotation: OBB orientation as a quaternion ``(x, y, z, w)`` (pybullet order).
        half_extents: OBB half sizes along its local axes, shape ``(3,)``;
            ``None`` for objects without a box (static openables).
        openness: in ``[0, 1]`` for openables, else ``None``.
        pickupable: whether the object can be picked up.
        broken: broken objects compare unequal to everything.
    """

    name: str
    object_type: str
    position: tuple[float, float, float]
    rotation: tuple[float, float, float, float]
    half_extents: tuple[float, float, float] | None
    openness: float | None
    pickupable: bool
    broken: bool = False


def obb_corners(pose: ObjectPose) -> np.ndarray | None:
    """The 8 corners of a pose's OBB in the world frame.

    Args:
        pose: the object pose.

    Returns:
        A ``(8, 3)`` float64 array, or ``None`` when the pose has no box.

    Examples:
        >>> p = ObjectPose("b", "box", (0, 0, 0), (0, 0, 0, 1), (1, 1, 1), None, True)
        >>> obb_corners(p).shape
        (8, 3)
    """
    if pose.half_extents is None:
        return None
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    local = signs * np.asarray(pose.half_extents, float)
    return local @ Rotation.from_quat(pose.rotation).as_matrix().T + np.asarray(
        pose.position, float
    )
