"""Furniture and openable models, built from parts in a local frame.

Local frame: origin on the floor at the footprint centre, x along the
width, y along the depth with the front face at ``+depth/2``, z up. A model
carries its receptacle surfaces (rectangles objects may rest on) and, for
openables, one moving part on a revolute (door, lid) or prismatic (drawer)
joint whose position is ``openness * joint_range``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from envs.classes import FURNITURE_TYPES, OPENABLE_TYPES
from envs.scenes.parts import DARK, METAL, WHITE, Part, box, cylinder

__all__ = ["FURNITURE_MODELS", "Articulation", "FurnitureModel", "Surface", "furniture_model"]

Color = tuple[float, float, float, float]


@dataclass(frozen=True)
class Surface:
    """A receptacle rectangle in the owner's local frame, at height ``z``.

    ``clear_height`` bounds the height of objects placed on it (the gap to
    the board above, on shelves).
    """

    x0: float
    x1: float
    y0: float
    y1: float
    z: float
    clear_height: float = 0.6


@dataclass(frozen=True)
class Articulation:
    """The moving part of an openable.

    Args:
        parts: the moving part's primitives, relative to the joint frame.
        joint: ``"revolute"`` or ``"prismatic"``.
        origin: the joint frame's position in the owner's local frame.
        axis: the joint axis in the owner's local frame.
        joint_range: joint position at openness 1 (radians or metres).
    """

    parts: tuple[Part, ...]
    joint: Literal["revolute", "prismatic"]
    origin: tuple[float, float, float]
    axis: tuple[float, float, float]
    joint_range: float


@dataclass(frozen=True)
class FurnitureModel:
    """One furniture or openable instance's geometry.

    Args:
        width: footprint size along local x, metres.
        depth: footprint size along local y, metres.
        height: overall height, metres.
        parts: static primitives.
        surfaces: where objects may rest.
        articulation: the moving part of an openable, else ``None``.
        clearance: free floor needed in front of the model (metres).
    """

    width: float
    depth: float
    height: float
    parts: tuple[Part, ...]
    surfaces: tuple[Surface, ...] = ()
    articulation: Articulation | None = None
    clearance: float = 0.5


def _top(w, d, z, margin=0.04) -> Surface:
    return Surface(-w / 2 + margin, w / 2 - margin, -d / 2 + margin, d / 2 - margin, z)


def _legs(w, d, h, color, r=0.025) -> tuple[Part, ...]:
    dx, dy = w / 2 - r - 0.02, d / 2 - r - 0.02
    return tuple(
        box(r, r, h / 2, at=(sx * dx, sy * dy, h / 2), color=color)
        for sx in (-1, 1)
        for sy in (-1, 1)
    )


def _table(w, d, h, color) -> FurnitureModel:
    top = box(w / 2, d / 2, 0.02, at=(0, 0, h - 0.02), color=color)
    return FurnitureModel(
        w, d, h, (top, *_legs(w, d, h - 0.04, color)), (_top(w, d, h),), clearance=0.4
    )


def _block(w, d, h, color, *, clearance=0.5, surface=True) -> FurnitureModel:
    body = box(w / 2, d / 2, h / 2, at=(0, 0, h / 2), color=color)
    return FurnitureModel(
        w, d, h, (body,), (_top(w, d, h),) if surface else (), clearance=clearance
    )


def _shelves(w, d, boards, color, *, thickness=0.02) -> FurnitureModel:
    h = boards[-1] + thickness
    sides = tuple(
        box(0.015, d / 2, h / 2, at=(sx * (w / 2 - 0.015), 0, h / 2), color=color) for sx in (-1, 1)
    )
    back = box(w / 2, 0.01, h / 2, at=(0, -d / 2 + 0.01, h / 2), color=color)
    planks = tuple(
        box(w / 2 - 0.03, d / 2 - 0.01, thickness / 2, at=(0, 0.01, z), color=color) for z in boards
    )
    gaps = [*np.diff(boards) - thickness - 0.03, 0.6]
    surfaces = tuple(
        Surface(-w / 2 + 0.06, w / 2 - 0.06, -d / 2 + 0.05, d / 2 - 0.04, z + thickness / 2, gap)
        for z, gap in zip(boards, gaps, strict=True)
    )
    return FurnitureModel(w, d, h, (*sides, back, *planks), surfaces, clearance=0.5)


def _seat(w, d, seat_h, back_h, color, *, arms=True) -> FurnitureModel:
    base = box(w / 2, d / 2, seat_h / 2, at=(0, 0, seat_h / 2), color=color)
    back = box(w / 2, 0.1, back_h / 2, at=(0, -d / 2 + 0.1, back_h / 2), color=color)
    parts = [base, back]
    inner = w / 2
    if arms:
        arm_h = seat_h + 0.2
        parts += [
            box(0.08, d / 2, arm_h / 2, at=(sx * (w / 2 - 0.08), 0, arm_h / 2), color=color)
            for sx in (-1, 1)
        ]
        inner = w / 2 - 0.16
    seat = Surface(-inner + 0.04, inner - 0.04, -d / 2 + 0.22, d / 2 - 0.05, seat_h)
    return FurnitureModel(w, d, back_h, tuple(parts), (seat,), clearance=0.5)


def _door(w, h, color, z0=0.0, *, swing=math.pi / 2) -> Articulation:
    """A door hinged on the left front edge, swinging out to ``+y``."""
    panel = box(w / 2, 0.012, h / 2, at=(w / 2, 0.012, h / 2), color=color)
    handle = box(0.012, 0.02, 0.05, at=(w - 0.06, 0.04, h / 2), color=METAL)
    return Articulation((panel, handle), "revolute", (-w / 2, 0.0, z0), (0, 0, 1), swing)


def _carcass(w, d, h, color, z0=0.0) -> Part:
    return box(w / 2, d / 2 - 0.012, h / 2, at=(0, -0.012, z0 + h / 2), color=color)


def _cabinet(rng, color) -> FurnitureModel:
    w, d, h = rng.uniform(0.6, 1.0), 0.5, rng.uniform(0.8, 1.0)
    door = _door(w, h - 0.04, _shade(color, 0.9), 0.02)
    door = Articulation(
        door.parts, door.joint, (-w / 2, d / 2 - 0.024, 0.02), door.axis, door.joint_range
    )
    return FurnitureModel(
        w, d, h, (_carcass(w, d, h, color),), (_top(w, d, h),), door, clearance=max(0.8, w + 0.05)
    )


def _fridge(rng, color) -> FurnitureModel:
    w, d, h = rng.uniform(0.7, 0.85), 0.7, rng.uniform(1.7, 1.9)
    door = _door(w, h - 0.04, _shade(color, 0.95), 0.02)
    door = Articulation(
        door.parts, door.joint, (-w / 2, d / 2 - 0.024, 0.02), door.axis, door.joint_range
    )
    return FurnitureModel(w, d, h, (_carcass(w, d, h, color),), (), door, clearance=0.9)


def _microwave(rng, color) -> FurnitureModel:
    w, d, h = rng.uniform(0.45, 0.55), 0.36, 0.3
    door = _door(w, h - 0.02, DARK, 0.01)
    door = Articulation(
        door.parts, door.joint, (-w / 2, d / 2 - 0.024, 0.01), door.axis, door.joint_range
    )
    return FurnitureModel(w, d, h, (_carcass(w, d, h, color),), (), door, clearance=0.5)


def _drawer(rng, color) -> FurnitureModel:
    w, d, h = rng.uniform(0.7, 1.0), 0.5, rng.uniform(0.75, 0.95)
    front = box(w / 2 - 0.02, 0.015, 0.14, at=(0, 0, 0), color=_shade(color, 0.85))
    tray = box(
        w / 2 - 0.04, d / 2 - 0.04, 0.1, at=(0, -d / 2 + 0.04, -0.02), color=_shade(color, 0.7)
    )
    knob = box(0.05, 0.015, 0.015, at=(0, 0.03, 0.0), color=METAL)
    slide = Articulation(
        (front, tray, knob), "prismatic", (0, d / 2 - 0.015, h - 0.18), (0, 1, 0), 0.36
    )
    lower = box(w / 2, d / 2 - 0.03, (h - 0.34) / 2, at=(0, -0.03, (h - 0.34) / 2), color=color)
    top = box(w / 2, d / 2, 0.02, at=(0, 0, h - 0.02), color=color)
    sides = tuple(
        box(0.02, d / 2 - 0.03, 0.16, at=(sx * (w / 2 - 0.02), -0.03, h - 0.2), color=color)
        for sx in (-1, 1)
    )
    return FurnitureModel(w, d, h, (lower, top, *sides), (_top(w, d, h),), slide, clearance=0.8)


def _safe(rng, color) -> FurnitureModel:
    s = rng.uniform(0.4, 0.5)
    door = _door(s - 0.04, s - 0.06, _shade(color, 0.8), 0.03)
    door = Articulation(
        door.parts, door.joint, (-s / 2 + 0.02, s / 2 - 0.024, 0.03), door.axis, door.joint_range
    )
    return FurnitureModel(
        s, s, s, (_carcass(s, s, s, color),), (_top(s, s, s),), door, clearance=0.7
    )


def _lid(w, d, thickness, color, z, *, swing=math.pi / 2) -> Articulation:
    """A lid hinged one thickness in from the back top edge, opening upwards.

    At 90 degrees the plate stands up in front of the hinge, so it never
    reaches the wall behind.
    """
    plate = box(
        w / 2,
        d / 2 - thickness / 2,
        thickness / 2,
        at=(0, d / 2 - thickness / 2, thickness / 2),
        color=color,
    )
    return Articulation((plate,), "revolute", (0, -d / 2 + thickness, z), (1, 0, 0), swing)


def _laundry_hamper(rng, color) -> FurnitureModel:
    w, d, h = rng.uniform(0.4, 0.5), 0.4, rng.uniform(0.55, 0.65)
    body = box(w / 2, d / 2, (h - 0.03) / 2, at=(0, 0, (h - 0.03) / 2), color=color)
    return FurnitureModel(
        w, d, h, (body,), (), _lid(w, d, 0.03, _shade(color, 0.8), h - 0.03), clearance=0.6
    )


def _toilet(rng, color) -> FurnitureModel:
    w, d = 0.42, rng.uniform(0.65, 0.72)
    tank = box(w / 2, 0.1, 0.2, at=(0, -d / 2 + 0.1, 0.6), color=color)
    bowl = box(0.17, d / 2 - 0.1, 0.2, at=(0, 0.1, 0.2), color=color)
    lid = _lid(0.34, d - 0.22, 0.03, _shade(color, 0.92), 0.4)
    lid = Articulation(lid.parts, lid.joint, (0, -d / 2 + 0.2, 0.4), lid.axis, lid.joint_range)
    tank_top = Surface(-w / 2 + 0.04, w / 2 - 0.04, -d / 2 + 0.03, -d / 2 + 0.17, 0.8)
    return FurnitureModel(w, d, 0.8, (tank, bowl), (tank_top,), lid, clearance=0.6)


def _shade(color, factor) -> Color:
    return (*np.clip(np.asarray(color[:3]) * factor, 0, 1).tolist(), 1.0)


Builder = Callable[[np.random.Generator, Color], FurnitureModel]

FURNITURE_MODELS: dict[str, Builder] = {
    "counter": lambda r, c: _block(r.uniform(1.2, 2.4), 0.6, 0.9, c, clearance=0.6),
    "dining_table": lambda r, c: _table(r.uniform(1.0, 1.6), r.uniform(0.8, 1.0), 0.75, c),
    "kitchen_island": lambda r, c: _block(
        r.uniform(1.2, 1.8), r.uniform(0.7, 0.9), 0.9, c, clearance=0.6
    ),
    "shelf": lambda r, c: _shelves(r.uniform(0.8, 1.2), 0.35, (0.05, 0.5, 0.95, 1.4), c),
    "chair": lambda r, c: _seat(0.45, 0.45, 0.45, 0.9, c, arms=False),
    "sofa": lambda r, c: _seat(r.uniform(1.6, 2.2), 0.85, 0.42, 0.8, c),
    "armchair": lambda r, c: _seat(0.85, 0.8, 0.42, 0.8, c),
    "coffee_table": lambda r, c: _table(r.uniform(0.9, 1.2), r.uniform(0.5, 0.6), 0.45, c),
    "tv_stand": lambda r, c: _tv_stand(r, c),
    "side_table": lambda r, c: _table(0.5, 0.5, 0.6, c),
    "bookshelf": lambda r, c: _shelves(
        r.uniform(0.8, 1.2), 0.35, (0.05, 0.45, 0.85, 1.25, 1.65), c
    ),
    "bed": lambda r, c: _bed(r, c),
    "nightstand": lambda r, c: _block(0.5, 0.45, 0.55, c, clearance=0.5),
    "desk": lambda r, c: _table(r.uniform(1.1, 1.5), 0.65, 0.75, c),
    "bathtub": lambda r, c: _bathtub(r, c),
    "sink_vanity": lambda r, c: _sink(r, c),
    "towel_shelf": lambda r, c: _shelves(r.uniform(0.6, 0.9), 0.3, (0.4, 0.9), c),
    "stool": lambda r, c: _stool(c),
    "cabinet": _cabinet,
    "fridge": _fridge,
    "microwave": _microwave,
    "drawer": _drawer,
    "safe": _safe,
    "laundry_hamper": _laundry_hamper,
    "toilet": _toilet,
}

if set(FURNITURE_MODELS) != set(FURNITURE_TYPES) | set(OPENABLE_TYPES):
    raise RuntimeError("furniture catalogue and class table disagree")


def _tv_stand(rng, color) -> FurnitureModel:
    w = rng.uniform(1.2, 1.8)
    stand = _block(w, 0.45, 0.5, color)
    tv = box(w * 0.35, 0.03, 0.3, at=(0, -0.15, 0.85), color=DARK)
    foot = box(0.08, 0.06, 0.05, at=(0, -0.15, 0.55), color=DARK)
    front = Surface(-w / 2 + 0.05, w / 2 - 0.05, -0.08, 0.19, 0.5)
    return FurnitureModel(w, 0.45, 1.15, (*stand.parts, tv, foot), (front,), clearance=0.5)


def _bed(rng, color) -> FurnitureModel:
    w, d = rng.choice([1.0, 1.4, 1.6]), rng.uniform(1.9, 2.1)
    frame = box(w / 2, d / 2, 0.15, at=(0, 0, 0.15), color=color)
    mattress = box(w / 2 - 0.03, d / 2 - 0.1, 0.12, at=(0, 0.07, 0.42), color=WHITE)
    head = box(w / 2, 0.05, 0.5, at=(0, -d / 2 + 0.05, 0.5), color=_shade(color, 0.8))
    top = Surface(-w / 2 + 0.12, w / 2 - 0.12, -d / 2 + 0.35, d / 2 - 0.15, 0.54)
    return FurnitureModel(w, d, 1.0, (frame, mattress, head), (top,), clearance=0.5)


def _bathtub(rng, color) -> FurnitureModel:
    w, d, h = rng.uniform(1.5, 1.7), 0.75, 0.55
    outer = box(w / 2, d / 2, 0.12, at=(0, 0, 0.12), color=color)
    walls = (
        box(w / 2, 0.05, h / 2, at=(0, d / 2 - 0.05, h / 2), color=color),
        box(w / 2, 0.05, h / 2, at=(0, -d / 2 + 0.05, h / 2), color=color),
        box(0.05, d / 2, h / 2, at=(w / 2 - 0.05, 0, h / 2), color=color),
        box(0.05, d / 2, h / 2, at=(-w / 2 + 0.05, 0, h / 2), color=color),
    )
    rim = Surface(-w / 2 + 0.1, -w / 2 + 0.4, -d / 2 + 0.12, d / 2 - 0.12, 0.24)
    return FurnitureModel(w, d, h, (outer, *walls), (rim,), clearance=0.5)


def _sink(rng, color) -> FurnitureModel:
    w = rng.uniform(0.8, 1.2)
    body = _block(w, 0.5, 0.85, color)
    basin = cylinder(0.17, 0.005, at=(0, 0, 0.855), color=WHITE)
    tap = box(0.015, 0.05, 0.06, at=(0, -0.2, 0.91), color=METAL)
    left = Surface(-w / 2 + 0.04, -0.22, -0.21, 0.21, 0.85)
    right = Surface(0.22, w / 2 - 0.04, -0.21, 0.21, 0.85)
    return FurnitureModel(w, 0.5, 0.97, (*body.parts, basin, tap), (left, right), clearance=0.6)


def _stool(color) -> FurnitureModel:
    seat = cylinder(0.18, 0.025, at=(0, 0, 0.625), color=color)
    leg = cylinder(0.03, 0.3, at=(0, 0, 0.3), color=DARK)
    return FurnitureModel(
        0.36, 0.36, 0.65, (seat, leg), (Surface(-0.1, 0.1, -0.1, 0.1, 0.65),), clearance=0.3
    )


def furniture_model(furniture_type: str, rng: np.random.Generator, color: Color) -> FurnitureModel:
    """Draw one instance of a furniture or openable type.

    Args:
        furniture_type: a furniture or openable class name.
        rng: the generator all random choices come from.
        color: the main RGBA colour.

    Returns:
        The instance's :class:`FurnitureModel`.

    Examples:
        >>> m = furniture_model("fridge", np.random.default_rng(0), (0.9, 0.9, 0.9, 1.0))
        >>> m.articulation.joint
        'revolute'
    """
    try:
        builder = FURNITURE_MODELS[furniture_type]
    except KeyError:
        raise KeyError(
            f"unknown furniture type {furniture_type!r}; valid: {sorted(FURNITURE_MODELS)}"
        ) from None
    return builder(rng, color)
