"""TaskSchedule: the seeded task order both env adapters follow."""

from __future__ import annotations

import pytest

from envs.tasks import TaskKey, TaskSchedule, make_task, split_tasks


def _ids(schedule: TaskSchedule, n: int) -> list[tuple]:
    tasks = [schedule.next() for _ in range(n)]
    return [(t.room_type, t.scene_seed, t.episode_index) for t in tasks]


def test_same_seed_same_sequence_other_seed_other_sequence():
    a, b, c = (TaskSchedule(split="val", seed=s) for s in (5, 5, 6))
    first = _ids(a, 6)
    assert first == _ids(b, 6)
    assert first != _ids(c, 6)
    a.seed(5)
    assert _ids(a, 6) == first


def test_split_tasks_come_from_that_split():
    val_scenes = {(k.room_type, k.scene_seed) for k in split_tasks("val")}
    for room_type, scene_seed, _ in _ids(TaskSchedule(split="val", seed=1), 10):
        assert (room_type, scene_seed) in val_scenes


def test_every_given_task_once_per_pass():
    keys = [TaskKey("val", "bathroom", 0, 20, e) for e in range(4)]
    schedule = TaskSchedule(tasks=keys, seed=0)
    first, second = _ids(schedule, 4), _ids(schedule, 4)
    assert sorted(first) == sorted(second) == [("bathroom", 20, e) for e in range(4)]


def test_single_task_repeats():
    task = make_task("kitchen", 3, 2)
    schedule = TaskSchedule(tasks=task)
    assert schedule.next() is task and schedule.next() is task


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"split": "dev"}, ValueError, "valid: train, val, test"),
        ({"tasks": []}, ValueError, "empty"),
        ({"tasks": ["bathroom"]}, TypeError, "Task or TaskKey"),
    ],
)
def test_bad_input(kwargs, error, match):
    with pytest.raises(error, match=match):
        TaskSchedule(**kwargs)
