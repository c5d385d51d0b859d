"""Primitive parts: the geometry every scene entity is built from.

A :class:`Part` is one box, cylinder or sphere in its owner's local frame.
Scenes are plain data made of parts, so they can be generated, cached and
tested without a physics client; :mod:`envs.scenes.builder` turns them into
pybullet bodies.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    "DARK",
    "METAL",
    "WHITE",
    "Part",
    "box",
    "cylinder",
    "sphere",
    "parts_bounds",
    "recentre",
    "scale_parts",
]

Shape = Literal["box", "cylinder", "sphere"]
IDENTITY = (0.0, 0.0, 0.0, 1.0)
# Colours of the non-coloured parts (screens, handles, porcelain) shared by all models.
DARK = (0.1, 0.1, 0.12, 1.0)
WHITE = (0.93, 0.93, 0.92, 1.0)
METAL = (0.75, 0.77, 0.8, 1.0)
# A cylinder lying along the local x axis.
ALONG_X = tuple(Rotation.from_euler("y", 90, degrees=True).as_quat())


@dataclass(frozen=True)
class Part:
    """One primitive in its owner's local frame.

    Args:
        shape: ``"box"``, ``"cylinder"`` (axis along the part's z) or ``"sphere"``.
        size: box half extents ``(hx, hy, hz)``; cylinder ``(radius, half_height)``;
            sphere ``(radius,)``.
        offset: the part centre in the owner's frame, metres.
        color: RGBA in ``[0, 1]``.
        orientation: quaternion ``(x, y, z, w)`` of the part in the owner's frame.
    """

    shape: Shape
    size: tuple[float, ...]
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    color: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)
    orientation: tuple[float, float, float, float] = IDENTITY

    def half_extents(self) -> np.ndarray:
        """Half extents of the part's axis-aligned box in the owner's frame."""
        if self.shape == "box":
            local = np.array(self.size, float)
        elif self.shape == "cylinder":
            local = np.array([self.size[0], self.size[0], self.size[1]], float)
        else:
            local = np.full(3, self.size[0], float)
        rotation = np.abs(Rotation.from_quat(self.orientation).as_matrix())
        return rotation @ local


def box(hx: float, hy: float, hz: float, *, at=(0.0, 0.0, 0.0), color=(0.6, 0.6, 0.6, 1.0)) -> Part:
    """A box part with half extents ``(hx, hy, hz)`` centred at ``at``."""
    return Part("box", (hx, hy, hz), tuple(map(float, at)), tuple(color))


def cylinder(
    radius: float,
    half_height: float,
    *,
    at=(0.0, 0.0, 0.0),
    color=(0.6, 0.6, 0.6, 1.0),
    lying=False,
) -> Part:
    """A cylinder part, upright (axis z) or ``lying`` along x."""
    orientation = ALONG_X if lying else IDENTITY
    return Part("cylinder", (radius, half_height), tuple(map(float, at)), tuple(color), orientation)


def sphere(radius: float, *, at=(0.0, 0.0, 0.0), color=(0.6, 0.6, 0.6, 1.0)) -> Part:
    """A sphere part of ``radius`` centred at ``at``."""
    return Part("sphere", (radius,), tuple(map(float, at)), tuple(color))


def parts_bounds(parts: tuple[Part, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The axis-aligned bounds ``(low, high)`` of parts in their owner's frame."""
    centres = np.array([p.offset for p in parts], float)
    halves = np.array([p.half_extents() for p in parts])
    return (centres - halves).min(0), (centres + halves).max(0)


def recentre(parts: tuple[Part, ...]) -> tuple[tuple[Part, ...], np.ndarray]:
    """Shift parts so that their bounding box is centred on the origin.

    Returns:
        The shifted parts and the box half extents.
    """
    low, high = parts_bounds(parts)
    centre = (low + high) / 2
    moved = tuple(replace(p, offset=tuple(np.asarray(p.offset) - centre)) for p in parts)
    return moved, (high - low) / 2


def scale_parts(parts: tuple[Part, ...], factor: float) -> tuple[Part, ...]:
    """Scale sizes and offsets of parts uniformly by ``factor``."""
    return tuple(
        replace(
            p,
            size=tuple(s * factor for s in p.size),
            offset=tuple(o * factor for o in p.offset),
        )
        for p in parts
    )
