"""Tests for mass_rl.evaluation.records: the crash-safe JSONL episode store."""

from __future__ import annotations

import json
import os
import warnings

import numpy as np
import pytest

from mass_rl.evaluation import EpisodeStore, to_jsonable, write_json_atomic


def _lines(path):
    return path.read_text(encoding="utf-8").splitlines()


def test_new_store_is_empty_and_creates_file_on_append(tmp_path):
    path = tmp_path / "deep" / "dir" / "episodes.jsonl"
    store = EpisodeStore(path)
    assert store.done_ids() == set()
    assert store.records() == []
    assert not path.exists()
    store.append({"id": "val/kitchen/0/0", "success": 1.0})
    assert path.exists()
    assert [json.loads(line) for line in _lines(path)] == [
        {"id": "val/kitchen/0/0", "success": 1.0}
    ]


def test_append_one_line_each_and_reopen(tmp_path):
    path = tmp_path / "episodes.jsonl"
    store = EpisodeStore(path)
    for i in range(3):
        store.append({"id": f"val/kitchen/0/{i}", "success": float(i % 2), "agent": {"name": "x"}})
    assert len(_lines(path)) == 3
    assert path.read_text().endswith("\n")
    reopened = EpisodeStore(path)
    assert reopened.done_ids() == {"val/kitchen/0/0", "val/kitchen/0/1", "val/kitchen/0/2"}
    assert [r["id"] for r in reopened.records()] == [f"val/kitchen/0/{i}" for i in range(3)]
    assert reopened.records() == store.records()
    assert len(reopened) == 3


def test_append_rejects_duplicates_and_missing_id(tmp_path):
    store = EpisodeStore(tmp_path / "episodes.jsonl")
    store.append({"id": "a"})
    with pytest.raises(ValueError, match="already stored"):
        store.append({"id": "a"})
    with pytest.raises(ValueError, match="id"):
        store.append({"success": 1.0})
    with pytest.raises(ValueError, match="id"):
        store.append({"id": 3})
    assert len(_lines(store.path)) == 1
    # A reopened store still refuses the duplicate.
    with pytest.raises(ValueError, match="already stored"):
        EpisodeStore(store.path).append({"id": "a"})


def test_append_writes_strict_json(tmp_path):
    store = EpisodeStore(tmp_path / "episodes.jsonl")
    stored = store.append(
        {
            "id": "a",
            "success": np.bool_(True),
            "num_fixed": np.int64(3),
            "energy_prop": float("nan"),
            "start_energy": np.float32(0.25),
            "pose": np.zeros(2),
            "max_steps": (250, 500),
        }
    )
    line = _lines(store.path)[0]
    assert "NaN" not in line
    parsed = json.loads(line)
    assert parsed == stored
    assert parsed == {
        "id": "a",
        "success": True,
        "num_fixed": 3,
        "energy_prop": None,
        "start_energy": 0.25,
        "pose": [0.0, 0.0],
        "max_steps": [250, 500],
    }


def test_truncated_last_line_is_dropped_with_warning(tmp_path):
    path = tmp_path / "episodes.jsonl"
    store = EpisodeStore(path)
    store.append({"id": "a", "success": 1.0})
    store.append({"id": "b", "success": 0.0})
    good = path.read_bytes()
    # A crash in the middle of writing the third record.
    path.write_bytes(good + b'{"id": "c", "succ')
    with pytest.warns(RuntimeWarning, match="truncated last line"):
        reopened = EpisodeStore(path)
    assert reopened.done_ids() == {"a", "b"}
    assert path.read_bytes() == good  # the partial line is gone from the file
    reopened.append({"id": "c", "success": 1.0})
    assert [json.loads(line)["id"] for line in _lines(path)] == ["a", "b", "c"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert EpisodeStore(path).done_ids() == {"a", "b", "c"}


def test_complete_last_line_without_newline_is_kept(tmp_path):
    path = tmp_path / "episodes.jsonl"
    path.write_text('{"id": "a", "x": 1}\n{"id": "b", "x": 2}', encoding="utf-8")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        store = EpisodeStore(path)
    assert store.done_ids() == {"a", "b"}
    store.append({"id": "c", "x": 3})
    assert [json.loads(line)["id"] for line in _lines(path)] == ["a", "b", "c"]


def test_corrupt_middle_line_is_an_error(tmp_path):
    path = tmp_path / "episodes.jsonl"
    path.write_text('{"id": "a"}\n{"id": "b"\n{"id": "c"}\n', encoding="utf-8")
    with pytest.raises(ValueError, match=":2: not a JSON line"):
        EpisodeStore(path)


@pytest.mark.parametrize(
    "content, match",
    [
        ('{"id": "a"}\n{"id": "a"}\n', "duplicate episode id"),
        ('{"id": "a"}\n[1, 2]\n', "not a record"),
        ('{"id": 7}\n', "not a record"),
    ],
)
def test_bad_records_in_file_are_errors(tmp_path, content, match):
    path = tmp_path / "episodes.jsonl"
    path.write_text(content, encoding="utf-8")
    with pytest.raises(ValueError, match=match):
        EpisodeStore(path)


def test_blank_lines_are_ignored(tmp_path):
    path = tmp_path / "episodes.jsonl"
    path.write_text('{"id": "a"}\n\n{"id": "b"}\n', encoding="utf-8")
    assert EpisodeStore(path).done_ids() == {"a", "b"}


def test_to_jsonable_rejects_unknown_types():
    with pytest.raises(TypeError):
        to_jsonable({"x": object()})
    with pytest.raises(TypeError):
        to_jsonable({1: "non-str key"})


def test_write_json_atomic(tmp_path):
    path = tmp_path / "out" / "summary.json"
    write_json_atomic(path, {"episodes": 1, "metrics": {"x": {"mean": float("nan"), "ci68": 0.0}}})
    write_json_atomic(path, {"episodes": 2, "metrics": {}})
    assert json.loads(path.read_text()) == {"episodes": 2, "metrics": {}}
    assert sorted(p.name for p in path.parent.iterdir()) == ["summary.json"]  # no temp left


def test_write_json_atomic_removes_what_killed_writers_left(tmp_path):
    import subprocess
    import sys

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    path = tmp_path / "summary.json"
    (tmp_path / f".summary.json.tmp.{dead.pid}").write_text("{")  # a killed writer's
    live = tmp_path / f".summary.json.tmp.{os.getppid()}"  # a live process's: kept
    live.write_text("{")
    write_json_atomic(path, {"episodes": 0, "metrics": {}})
    assert sorted(p.name for p in tmp_path.iterdir()) == [live.name, "summary.json"]
