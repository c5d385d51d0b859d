"""The canonical splits: per room type 20 train, 5 val and 5 test scenes.

Scene seeds are fixed and disjoint across splits (train 0-19, val 20-24,
test 25-29 within each room type), so the splits are identical on every
machine. Evaluation order is a fixed permutation of a split's
(scene, episode) pairs, so the first N episodes spread over scenes and
change counts.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from envs.scenes.layout import ROOM_TYPES
from envs.tasks.generate import EPISODES_PER_SCENE, Task, make_task

__all__ = ["SPLITS", "TaskKey", "scene_seeds", "split_tasks"]

SPLITS: dict[str, range] = {"train": range(0, 20), "val": range(20, 25), "test": range(25, 30)}
_ORDER_SEEDS = {"train": 11, "val": 22, "test": 33}


@dataclass(frozen=True)
class TaskKey:
    """A split's handle on one task; ``make()`` builds it."""

    split: str
    room_type: str
    scene_index: int
    scene_seed: int
    episode_index: int

    @property
    def id(self) -> str:
        return f"{self.split}/{self.room_type}/{self.scene_index}/{self.episode_index}"

    def make(self) -> Task:
        return make_task(self.room_type, self.scene_seed, self.episode_index)


def _check_split(split: str) -> None:
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; valid: {', '.join(SPLITS)}")


def scene_seeds(split: str) -> list[tuple[str, int]]:
    """``(room_type, scene_seed)`` of every scene of ``split``, room types in order.

    Examples:
        >>> len(scene_seeds("val"))
        20
    """
    _check_split(split)
    return [(room_type, seed) for room_type in ROOM_TYPES for seed in SPLITS[split]]


@cache
def split_tasks(split: str) -> tuple[TaskKey, ...]:
    """Every task of ``split`` in the canonical evaluation order.

    Args:
        split: ``"train"`` (4000 tasks), ``"val"`` (1000) or ``"test"`` (1000).

    Returns:
        The task keys; take the first N for an N-episode evaluation.

    Examples:
        >>> keys = split_tasks("val")
        >>> len(keys), keys[0].split
        (1000, 'val')
    """
    _check_split(split)
    keys = []
    per_type = len(SPLITS[split])
    for t, (room_type, seed) in enumerate(scene_seeds(split)):
        index = t % per_type
        keys += [TaskKey(split, room_type, index, seed, e) for e in range(EPISODES_PER_SCENE)]
    order = np.random.default_rng(_ORDER_SEEDS[split]).permutation(len(keys))
    return tuple(keys[k] for k in order)
