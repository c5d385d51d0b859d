"""Which task each reset starts: the order both env adapters follow.

A :class:`TaskSchedule` walks a split's tasks (or a given list) in an order
drawn from its seed: a fresh permutation per pass, so every task comes once
per pass and the same seed always gives the same sequence.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from envs.tasks.generate import Task
from envs.tasks.splits import TaskKey, split_tasks

__all__ = ["TaskSchedule"]


class TaskSchedule:
    """A seeded, endless sequence of tasks.

    Args:
        split: keyword-only; the split whose tasks are drawn (``train``,
            ``val`` or ``test``) when ``tasks`` is ``None``.
        tasks: keyword-only; a :class:`~envs.tasks.Task`, a
            :class:`~envs.tasks.TaskKey`, or a sequence of them, to draw from
            instead of a split.
        seed: keyword-only; seeds the order.

    Raises:
        ValueError: for an unknown split or an empty task list.
        TypeError: when ``tasks`` holds something other than tasks or keys.

    Examples:
        >>> schedule = TaskSchedule(split="val", seed=0)
        >>> first = schedule.next()
        >>> schedule.seed(0)
        >>> schedule.next() is first
        True
    """

    def __init__(
        self,
        *,
        split: str = "train",
        tasks: Task | TaskKey | Sequence[Task | TaskKey] | None = None,
        seed: int = 0,
    ):
        self.items: tuple[Task | TaskKey, ...] = (
            split_tasks(split) if tasks is None else _as_items(tasks)
        )
        self.seed(seed)

    def seed(self, seed: int) -> None:
        """Restart the sequence from ``seed``."""
        self._rng = np.random.default_rng(int(seed))
        self._order: list[int] = []

    def next(self) -> Task:
        """The next task of the sequence."""
        if not self._order:
            self._order = self._rng.permutation(len(self.items)).tolist()
        item = self.items[self._order.pop(0)]
        return item if isinstance(item, Task) else item.make()


def _as_items(tasks) -> tuple[Task | TaskKey, ...]:
    items = (tasks,) if isinstance(tasks, Task | TaskKey) else tuple(tasks)
    if not items:
        raise ValueError("tasks is empty; give at least one Task or TaskKey, or None for a split")
    bad = [type(t).__name__ for t in items if not isinstance(t, Task | TaskKey)]
    if bad:
        raise TypeError(f"tasks must be Task or TaskKey objects, got {', '.join(sorted(set(bad)))}")
    return items
