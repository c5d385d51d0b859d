"""Tests for mass_rl.evaluation.launcher.process_map: results once each, dead workers replaced.

The functions the workers run are module-level (here and in launcher_faults.py,
shared with the Ray launcher's tests), so the spawned workers import them (pytest
puts this folder on ``sys.path``, which the workers inherit). Each test starts two
small processes: about a second.
"""

from __future__ import annotations

import pytest
from launcher_faults import DiesOnce, Refused, always_dies, refuse, square

from mass_rl.evaluation.launcher import process_map


class _Unpicklable(Exception):
    pass


def _unpicklable_error(x: int) -> int:
    raise _Unpicklable(lambda: x)  # a lambda does not pickle


def test_every_result_comes_once():
    assert sorted(process_map(square, range(7), workers=2)) == [x * x for x in range(7)]
    assert list(process_map(square, [3], workers=4)) == [9]  # at most one worker per item
    assert list(process_map(square, [], workers=2)) == []
    with pytest.raises(ValueError, match="workers must be >= 1"):
        list(process_map(square, [1], workers=0))


def test_a_killed_worker_has_its_item_run_again_on_a_new_worker(tmp_path, caplog):
    results = list(process_map(DiesOnce(2, tmp_path / "died"), range(5), workers=2))
    assert (tmp_path / "died").exists(), "a worker was killed"
    assert sorted(square for square, _ in results) == [x * x for x in range(5)]
    assert len({pid for _, pid in results}) >= 2
    assert "a worker died (exit code -9) running 2; running it again" in caplog.text


def test_an_item_that_kills_every_worker_is_an_error():
    with pytest.raises(RuntimeError, match=r"^1 killed 2 worker processes .* -9"):
        list(process_map(always_dies, [1], workers=1, retries=1))


def test_an_exception_in_a_worker_is_raised_here_with_its_traceback():
    with pytest.raises(Refused, match=r"^no [01]$") as info:  # whichever fails first
        list(process_map(refuse, [0, 1], workers=2))
    assert "in refuse" in str(info.value.__cause__)
    with pytest.raises(RuntimeError, match=r"_Unpicklable\(.*\) does not pickle"):
        list(process_map(_unpicklable_error, [0], workers=1))
