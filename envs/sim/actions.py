"""RoomR's two-phase action set, in RoomR's order."""

from __future__ import annotations

import numpy as np

from envs.classes import OPENABLE_TYPES, PICKUPABLE_TYPES

__all__ = ["ACTIONS", "ACTION_INDEX", "action_index"]

NAVIGATION = (
    "done",
    "move_ahead",
    "move_left",
    "move_right",
    "move_back",
    "rotate_right",
    "rotate_left",
    "stand",
    "crouch",
    "look_up",
    "look_down",
    "drop_held_object_with_snap",
)
ACTIONS: tuple[str, ...] = (
    *NAVIGATION,
    *(f"open_by_type_{t}" for t in OPENABLE_TYPES),
    *(f"pickup_{t}" for t in PICKUPABLE_TYPES),
)
ACTION_INDEX: dict[str, int] = {name: i for i, name in enumerate(ACTIONS)}


def action_index(action: int | str) -> int:
    """Resolve an action given by name or index.

    Args:
        action: an index into :data:`ACTIONS` or an action name.

    Returns:
        The action index.

    Raises:
        ValueError: for an unknown name or an index out of range.

    Examples:
        >>> action_index("move_ahead")
        1
    """
    if isinstance(action, str):
        if action not in ACTION_INDEX:
            raise ValueError(f"unknown action {action!r}; valid names: {', '.join(ACTIONS)}")
        return ACTION_INDEX[action]
    # An integer scalar of any kind (Python, numpy, a 0-d array); never a bool or a float,
    # which int() would silently truncate.
    value = np.asarray(action)
    if isinstance(action, bool) or value.ndim != 0 or not np.issubdtype(value.dtype, np.integer):
        raise ValueError(
            f"action must be an integer index or an action name, got {action!r} "
            f"({type(action).__name__}); valid: 0..{len(ACTIONS) - 1} or a name of envs.ACTIONS"
        )
    index = int(action)
    if not 0 <= index < len(ACTIONS):
        raise ValueError(f"action index {index} out of range; valid: 0..{len(ACTIONS) - 1}")
    return index
