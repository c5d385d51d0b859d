"""The pickupable object catalogue: one fixed shape per type.

Each type keeps its shape; instances vary colour (around the type's base
colour) and scale (``SCALE_RANGE``). Shapes are pybullet primitives because
TinyRenderer renders a few primitives far faster than meshes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from envs.classes import PICKUPABLE_TYPES
from envs.scenes.parts import DARK, METAL, WHITE, Part, box, cylinder, recentre, scale_parts, sphere

__all__ = ["OBJECT_MODELS", "SCALE_RANGE", "ObjectModel", "object_parts"]

SCALE_RANGE = (0.85, 1.15)
Placement = Literal["surface", "floor", "any"]
Color = tuple[float, float, float, float]


@dataclass(frozen=True)
class ObjectModel:
    """How to build one pickupable type.

    Args:
        build: maps an instance colour to the type's parts (unit scale).
        color: the type's base RGBA colour; instances jitter around it.
        placement: where instances may rest: on receptacle ``"surface"``s, the
            ``"floor"``, or ``"any"``.
    """

    build: Callable[[Color], tuple[Part, ...]]
    color: Color
    placement: Placement = "surface"


def _m(build, color, placement: Placement = "surface") -> ObjectModel:
    return ObjectModel(build, tuple(color), placement)


OBJECT_MODELS: dict[str, ObjectModel] = {
    "credit_card": _m(lambda c: (box(0.043, 0.027, 0.003, color=c),), (0.2, 0.35, 0.8, 1)),
    "key_chain": _m(
        lambda c: (
            box(0.025, 0.012, 0.005, color=METAL),
            cylinder(0.015, 0.004, at=(0.035, 0, 0), color=c),
        ),
        (0.85, 0.2, 0.2, 1),
    ),
    "pen": _m(lambda c: (cylinder(0.007, 0.075, color=c, lying=True),), (0.1, 0.2, 0.7, 1)),
    "pencil": _m(lambda c: (box(0.085, 0.005, 0.005, color=c),), (0.95, 0.8, 0.1, 1)),
    "cell_phone": _m(
        lambda c: (
            box(0.036, 0.072, 0.005, color=c),
            box(0.03, 0.062, 0.001, at=(0, 0, 0.005), color=DARK),
        ),
        (0.3, 0.3, 0.35, 1),
    ),
    "remote_control": _m(lambda c: (box(0.025, 0.09, 0.011, color=c),), (0.15, 0.15, 0.15, 1)),
    "watch": _m(
        lambda c: (cylinder(0.021, 0.006, color=METAL), box(0.011, 0.06, 0.002, color=c)),
        (0.45, 0.25, 0.1, 1),
    ),
    "cd": _m(lambda c: (cylinder(0.06, 0.0015, color=c),), (0.8, 0.8, 0.85, 1)),
    "book": _m(lambda c: (box(0.1, 0.14, 0.022, color=c),), (0.6, 0.15, 0.15, 1), "any"),
    "laptop": _m(
        lambda c: (
            box(0.16, 0.11, 0.01, color=c),
            box(0.16, 0.006, 0.1, at=(0, 0.106, 0.11), color=DARK),
        ),
        (0.55, 0.56, 0.6, 1),
    ),
    "mug": _m(
        lambda c: (
            cylinder(0.042, 0.05, color=c),
            box(0.012, 0.006, 0.03, at=(0.052, 0, 0), color=c),
        ),
        (0.9, 0.9, 0.85, 1),
    ),
    "cup": _m(lambda c: (cylinder(0.035, 0.045, color=c),), (0.3, 0.6, 0.9, 1)),
    "bowl": _m(lambda c: (cylinder(0.08, 0.03, color=c),), (0.85, 0.55, 0.2, 1)),
    "plate": _m(lambda c: (cylinder(0.12, 0.01, color=c),), (0.95, 0.95, 0.95, 1)),
    "pan": _m(
        lambda c: (
            cylinder(0.12, 0.02, color=c),
            box(0.1, 0.015, 0.01, at=(0.21, 0, 0.01), color=DARK),
        ),
        (0.2, 0.2, 0.22, 1),
    ),
    "pot": _m(
        lambda c: (
            cylinder(0.12, 0.075, color=c),
            box(0.03, 0.015, 0.01, at=(0.145, 0, 0.05), color=DARK),
            box(0.03, 0.015, 0.01, at=(-0.145, 0, 0.05), color=DARK),
        ),
        (0.65, 0.65, 0.7, 1),
    ),
    "kettle": _m(
        lambda c: (
            cylinder(0.08, 0.09, color=c),
            box(0.04, 0.012, 0.012, at=(0.11, 0, 0.03), color=c),
        ),
        (0.8, 0.1, 0.1, 1),
    ),
    "bottle": _m(
        lambda c: (
            cylinder(0.035, 0.08, color=c),
            cylinder(0.014, 0.035, at=(0, 0, 0.115), color=c),
        ),
        (0.2, 0.7, 0.4, 1),
    ),
    "wine_bottle": _m(
        lambda c: (
            cylinder(0.04, 0.1, color=c),
            cylinder(0.014, 0.05, at=(0, 0, 0.15), color=DARK),
        ),
        (0.1, 0.3, 0.15, 1),
    ),
    "spray_bottle": _m(
        lambda c: (
            box(0.04, 0.025, 0.08, color=c),
            box(0.02, 0.035, 0.02, at=(0, 0.01, 0.1), color=WHITE),
        ),
        (0.2, 0.5, 0.9, 1),
    ),
    "soap_bottle": _m(
        lambda c: (
            cylinder(0.03, 0.065, color=c),
            cylinder(0.008, 0.02, at=(0, 0, 0.085), color=WHITE),
        ),
        (0.9, 0.5, 0.7, 1),
    ),
    "soap_bar": _m(lambda c: (box(0.045, 0.03, 0.015, color=c),), (0.95, 0.85, 0.6, 1)),
    "salt_shaker": _m(
        lambda c: (
            cylinder(0.02, 0.035, color=WHITE),
            cylinder(0.021, 0.008, at=(0, 0, 0.043), color=c),
        ),
        (0.7, 0.7, 0.72, 1),
    ),
    "apple": _m(lambda c: (sphere(0.04, color=c),), (0.8, 0.1, 0.1, 1)),
    "tomato": _m(lambda c: (sphere(0.034, color=c),), (0.9, 0.25, 0.15, 1)),
    "potato": _m(lambda c: (box(0.05, 0.035, 0.03, color=c),), (0.7, 0.55, 0.3, 1)),
    "bread": _m(lambda c: (box(0.13, 0.06, 0.055, color=c),), (0.8, 0.6, 0.3, 1)),
    "egg": _m(lambda c: (sphere(0.025, color=c),), (0.98, 0.95, 0.88, 1)),
    "tissue_box": _m(
        lambda c: (
            box(0.12, 0.06, 0.05, color=c),
            box(0.04, 0.02, 0.01, at=(0, 0, 0.055), color=WHITE),
        ),
        (0.4, 0.7, 0.8, 1),
    ),
    "toilet_paper": _m(lambda c: (cylinder(0.055, 0.05, color=c),), (0.97, 0.97, 0.97, 1)),
    "candle": _m(lambda c: (cylinder(0.035, 0.06, color=c),), (0.95, 0.9, 0.7, 1)),
    "vase": _m(
        lambda c: (cylinder(0.06, 0.1, color=c), sphere(0.07, at=(0, 0, -0.06), color=c)),
        (0.3, 0.4, 0.8, 1),
    ),
    "alarm_clock": _m(
        lambda c: (
            box(0.06, 0.03, 0.05, color=c),
            box(0.045, 0.001, 0.035, at=(0, -0.031, 0), color=WHITE),
        ),
        (0.9, 0.3, 0.2, 1),
    ),
    "statue": _m(
        lambda c: (box(0.05, 0.05, 0.02, color=DARK), sphere(0.05, at=(0, 0, 0.07), color=c)),
        (0.75, 0.65, 0.3, 1),
    ),
    "basketball": _m(lambda c: (sphere(0.12, color=c),), (0.9, 0.45, 0.1, 1), "floor"),
    "teddy_bear": _m(
        lambda c: (sphere(0.1, color=c), sphere(0.07, at=(0, 0, 0.15), color=c)),
        (0.6, 0.4, 0.2, 1),
        "any",
    ),
    "pillow": _m(lambda c: (box(0.25, 0.17, 0.06, color=c),), (0.8, 0.8, 0.95, 1), "any"),
    "box": _m(lambda c: (box(0.15, 0.15, 0.12, color=c),), (0.7, 0.55, 0.35, 1), "any"),
    "towel": _m(lambda c: (box(0.2, 0.12, 0.02, color=c),), (0.3, 0.7, 0.7, 1)),
    "dish_sponge": _m(
        lambda c: (
            box(0.05, 0.035, 0.012, color=c),
            box(0.05, 0.035, 0.005, at=(0, 0, 0.017), color=DARK),
        ),
        (0.95, 0.85, 0.2, 1),
    ),
}

if set(OBJECT_MODELS) != set(PICKUPABLE_TYPES):  # the catalogue and the class table must agree
    raise RuntimeError(
        f"catalogue/class table mismatch: {set(OBJECT_MODELS) ^ set(PICKUPABLE_TYPES)}"
    )


def object_parts(
    object_type: str, rng: np.random.Generator
) -> tuple[tuple[Part, ...], tuple[float, float, float], Color, float]:
    """Draw one instance of a pickupable type.

    Args:
        object_type: a key of :data:`OBJECT_MODELS`.
        rng: the generator all random choices come from.

    Returns:
        ``(parts, half_extents, color, scale)``: parts centred on their
        bounding box, the box's half extents, the instance colour and scale.

    Examples:
        >>> parts, half, color, scale = object_parts("mug", np.random.default_rng(0))
        >>> len(parts)
        2
    """
    model = OBJECT_MODELS[object_type]
    jitter = rng.uniform(-0.12, 0.12, size=3)
    color = (*np.clip(np.asarray(model.color[:3]) + jitter, 0.02, 0.98).tolist(), 1.0)
    scale = float(rng.uniform(*SCALE_RANGE))
    parts, half = recentre(scale_parts(model.build(tuple(color)), scale))
    return parts, tuple(float(h) for h in half), tuple(color), scale
