"""What the launcher tests' workers run: results, refusals and deaths.

Module-level, so spawned worker processes and Ray actors import it from this
folder (pytest puts it on ``sys.path``; workers inherit it, and ``ray_map``
hands the driver's to its actors).
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable
from pathlib import Path


def square(x: int) -> int:
    return x * x


def kill_self() -> None:
    """Die as an OOM kill would: SIGKILL, no cleanup."""
    os.kill(os.getpid(), signal.SIGKILL)


def exit_at_once() -> None:
    """Die as a crashed extension would: ``os._exit(1)``, no cleanup."""
    os._exit(1)


class DiesOnce:
    """``x -> (x * x, pid)``, but the first worker to get ``item`` dies (``marker`` remembers).

    Args:
        item: the item whose first worker dies.
        marker: a file that does not exist yet; created before dying.
        die: keyword-only; how the worker dies (:func:`kill_self`, :func:`exit_at_once`).
    """

    def __init__(self, item: int, marker: Path, *, die: Callable[[], None] = kill_self):
        self.item, self.marker, self.die = item, marker, die

    def __call__(self, x: int) -> tuple[int, int]:
        if x == self.item and not self.marker.exists():
            self.marker.touch()
            self.die()
        return x * x, os.getpid()


def always_dies(x: int) -> int:
    kill_self()
    return x


class Refused(ValueError):
    pass


def refuse(x: int) -> int:
    raise Refused(f"no {x}")
