"""The options both env adapters (torchrl, gymnasium) accept, validated in one place."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

from envs.sim.core import RearrangeSim
from envs.sim.world import RENDERERS
from envs.tasks.generate import Task
from envs.tasks.schedule import TaskSchedule
from envs.tasks.splits import SPLITS, TaskKey

__all__ = ["EnvConfig"]


@dataclass(frozen=True)
class EnvConfig:
    """Options of a rearrangement env.

    Args:
        split: the split whose tasks resets draw (``train``, ``val``, ``test``).
        tasks: a :class:`~envs.tasks.Task`, a :class:`~envs.tasks.TaskKey` or a
            sequence of them to draw from instead of the split.
        width: image width in pixels (benchmark default 224).
        height: image height in pixels (benchmark default 224).
        fov_deg: vertical field of view in degrees (default 90).
        max_steps: step budgets ``(walkthrough, unshuffle)`` (RoomR: 250, 500).
        privileged: add the ground-truth entries (``privileged`` observations).
        renderer: ``"tiny"`` (CPU TinyRenderer, default) or ``"egl"`` (GPU).

    Raises:
        ValueError: for an unknown split or renderer, or a bad image or budget
            option (checked when the simulator is built).

    Examples:
        >>> EnvConfig.from_options({"split": "val", "width": 64}).height
        224
        >>> EnvConfig.from_options({"widht": 64})
        Traceback (most recent call last):
        ...
        TypeError: env.__init__() got an unexpected keyword argument 'widht'; valid options: ...
    """

    split: str = "train"
    tasks: Task | TaskKey | Sequence[Task | TaskKey] | None = None
    width: int = 224
    height: int = 224
    fov_deg: float = 90.0
    max_steps: tuple[int, int] = (250, 500)
    privileged: bool = False
    renderer: str = "tiny"

    def __post_init__(self):
        if self.split not in SPLITS:
            raise ValueError(f"unknown split {self.split!r}; valid: {', '.join(SPLITS)}")
        if self.renderer not in RENDERERS:
            raise ValueError(f"unknown renderer {self.renderer!r}; valid: {', '.join(RENDERERS)}")

    @classmethod
    def from_options(cls, options: Mapping[str, Any], *, owner: str = "env") -> EnvConfig:
        """Build from keyword options, naming the valid ones when one is unknown.

        Args:
            options: the keyword options.
            owner: keyword-only; the class named in the error.

        Returns:
            The validated options.

        Raises:
            TypeError: in Python's own wording ("got an unexpected keyword
                argument"), which wrappers such as torchrl's ``GymEnv`` look
                for when they probe optional arguments.
        """
        valid = [f.name for f in fields(cls)]
        unknown = sorted(set(options) - set(valid))
        if unknown:
            raise TypeError(
                f"{owner}.__init__() got an unexpected keyword argument {unknown[0]!r}; "
                f"valid options: {', '.join(valid)}"
            )
        return cls(**options)

    def make_sim(self) -> RearrangeSim:
        """The simulator core these options describe."""
        return RearrangeSim(
            width=self.width,
            height=self.height,
            fov_deg=self.fov_deg,
            max_steps=self.max_steps,
            privileged=self.privileged,
            renderer=self.renderer,
        )

    def make_schedule(self, seed: int = 0) -> TaskSchedule:
        """The task sequence resets follow, seeded with ``seed``."""
        return TaskSchedule(split=self.split, tasks=self.tasks, seed=seed)
