"""Tests for mass_rl.evaluation.launcher.process_map: results once each, dead workers replaced.

The functions the workers run are module-level here, so the spawned workers
import them from this module (pytest puts its folder on ``sys.path``, which
the workers inherit). Each test starts two small processes: about a second.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from mass_rl.evaluation.launcher import process_map


def _square(x: int) -> int:
    return x * x


class _DiesOnce:
    """``_square``, but the first worker to get ``item`` SIGKILLs itself (``marker`` remembers)."""

    def __init__(self, item: int, marker: Path):
        self.item, self.marker = item, marker

    def __call__(self, x: int) -> tuple[int, int]:
        if x == self.item and not self.marker.exists():
            self.marker.touch()
            os.kill(os.getpid(), signal.SIGKILL)
        return x * x, os.getpid()


def _always_dies(x: int) -> int:
    os.kill(os.getpid(), signal.SIGKILL)
    return x


class _Refused(ValueError):
    pass


def _refuse(x: int) -> int:
    raise _Refused(f"no {x}")


class _Unpicklable(Exception):
    pass


def _unpicklable_error(x: int) -> int:
    raise _Unpicklable(lambda: x)  # a lambda does not pickle


def test_every_result_comes_once():
    assert sorted(process_map(_square, range(7), workers=2)) == [x * x for x in range(7)]
    assert list(process_map(_square, [3], workers=4)) == [9]  # at most one worker per item
    assert list(process_map(_square, [], workers=2)) == []
    with pytest.raises(ValueError, match="workers must be >= 1"):
        list(process_map(_square, [1], workers=0))


def test_a_killed_worker_has_its_item_run_again_on_a_new_worker(tmp_path, caplog):
    results = list(process_map(_DiesOnce(2, tmp_path / "died"), range(5), workers=2))
    assert (tmp_path / "died").exists(), "a worker was killed"
    assert sorted(square for square, _ in results) == [x * x for x in range(5)]
    assert len({pid for _, pid in results}) >= 2
    assert "a worker died (exit code -9) running 2; running it again" in caplog.text


def test_an_item_that_kills_every_worker_is_an_error():
    with pytest.raises(RuntimeError, match=r"^1 killed 2 worker processes .* -9"):
        list(process_map(_always_dies, [1], workers=1, retries=1))


def test_an_exception_in_a_worker_is_raised_here_with_its_traceback():
    with pytest.raises(_Refused, match=r"^no [01]$") as info:  # whichever fails first
        list(process_map(_refuse, [0, 1], workers=2))
    assert "in _refuse" in str(info.value.__cause__)
    with pytest.raises(RuntimeError, match=r"_Unpicklable\(.*\) does not pickle"):
        list(process_map(_unpicklable_error, [0], workers=1))
