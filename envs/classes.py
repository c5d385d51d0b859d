"""The one class table shared by segmentation, maps and metrics.

Index 0 is background/structure (floor, walls, ceiling); then furniture,
openable and pickupable types. Code looks classes up by name
(``CLASS_INDEX["mug"]``), never by a magic number.
"""

from __future__ import annotations

from typing import Literal

__all__ = [
    "CLASSES",
    "CLASS_INDEX",
    "CLASS_KIND",
    "FURNITURE_TYPES",
    "OPENABLE_TYPES",
    "PICKUPABLE_TYPES",
    "ClassKind",
    "class_index",
]

ClassKind = Literal["structure", "furniture", "openable", "pickupable"]

FURNITURE_TYPES: tuple[str, ...] = (
    "counter",
    "dining_table",
    "kitchen_island",
    "shelf",
    "chair",
    "sofa",
    "armchair",
    "coffee_table",
    "tv_stand",
    "side_table",
    "bookshelf",
    "bed",
    "nightstand",
    "desk",
    "bathtub",
    "sink_vanity",
    "towel_shelf",
    "stool",
)

OPENABLE_TYPES: tuple[str, ...] = (
    "cabinet",
    "fridge",
    "microwave",
    "drawer",
    "safe",
    "laundry_hamper",
    "toilet",
)

PICKUPABLE_TYPES: tuple[str, ...] = (
    "credit_card",
    "key_chain",
    "pen",
    "pencil",
    "cell_phone",
    "remote_control",
    "watch",
    "cd",
    "book",
    "laptop",
    "mug",
    "cup",
    "bowl",
    "plate",
    "pan",
    "pot",
    "kettle",
    "bottle",
    "wine_bottle",
    "spray_bottle",
    "soap_bottle",
    "soap_bar",
    "salt_shaker",
    "apple",
    "tomato",
    "potato",
    "bread",
    "egg",
    "tissue_box",
    "toilet_paper",
    "candle",
    "vase",
    "alarm_clock",
    "statue",
    "basketball",
    "teddy_bear",
    "pillow",
    "box",
    "towel",
    "dish_sponge",
)

CLASSES: tuple[str, ...] = ("structure", *FURNITURE_TYPES, *OPENABLE_TYPES, *PICKUPABLE_TYPES)

CLASS_INDEX: dict[str, int] = {name: i for i, name in enumerate(CLASSES)}

CLASS_KIND: dict[str, ClassKind] = {
    "structure": "structure",
    **{name: "furniture" for name in FURNITURE_TYPES},
    **{name: "openable" for name in OPENABLE_TYPES},
    **{name: "pickupable" for name in PICKUPABLE_TYPES},
}


def class_index(name: str) -> int:
    """Index of a class in :data:`CLASSES`.

    Args:
        name: a class name such as ``"mug"``.

    Returns:
        The index into :data:`CLASSES`.

    Raises:
        KeyError: if ``name`` is not a class; the message lists the valid names.

    Examples:
        >>> class_index("structure")
        0
    """
    try:
        return CLASS_INDEX[name]
    except KeyError:
        raise KeyError(f"unknown class {name!r}; valid classes: {', '.join(CLASSES)}") from None
