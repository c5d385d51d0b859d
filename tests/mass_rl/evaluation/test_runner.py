"""Tests for mass_rl.evaluation.runner with a fake simulator and agent.

The fakes follow the simulator protocol evaluate.py relies on: ``reset(task)``,
``step(action) -> (obs, reward, done, info)`` with ``done`` ending both phases,
``episode_metrics()``, ``steps_per_phase`` and ``action_names``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import pytest

from mass_rl.evaluation import (
    EpisodeStore,
    evaluate,
    format_table,
    metric_names,
    record_episodes,
    run_episode,
    summarize,
)

ACTIONS = ("move_ahead", "rotate_left", "pickup", "drop", "done")
DONE = ACTIONS.index("done")


@dataclass(frozen=True)
class FakeTask:
    room_type: str
    scene_seed: int
    episode_index: int


@dataclass(frozen=True)
class FakeKey:
    split: str
    room_type: str
    scene_index: int
    scene_seed: int
    episode_index: int

    @property
    def id(self) -> str:
        return f"{self.split}/{self.room_type}/{self.scene_index}/{self.episode_index}"

    def make(self) -> FakeTask:
        return FakeTask(self.room_type, self.scene_seed, self.episode_index)


def fake_keys(n: int, split: str = "val") -> list[FakeKey]:
    rooms = ("kitchen", "living_room")
    return [FakeKey(split, rooms[i % 2], i // 2, 1000 + i // 2, i % 3) for i in range(n)]


class FakeSim:
    """Two phases; ``done`` (or the phase's step budget) ends a phase."""

    action_names = ACTIONS

    def __init__(self, max_steps=(6, 8)):
        self.max_steps = max_steps
        self.task = None
        self.resets = 0

    def _obs(self):
        return {
            "rgb": np.zeros((4, 4, 3), np.uint8),
            "phase": np.array(self._phase),
            "step": np.array(sum(self._steps)),
        }

    def reset(self, task):
        self.task = task
        self.resets += 1
        self._phase = 0
        self._steps = [0, 0]
        self._ended = False
        return self._obs()

    def step(self, action):
        assert not self._ended, "step after the episode ended"
        if isinstance(action, str):
            action = ACTIONS.index(action)
        assert 0 <= int(action) < len(ACTIONS)
        self._steps[self._phase] += 1
        if action == DONE or self._steps[self._phase] >= self.max_steps[self._phase]:
            if self._phase == 0:
                self._phase = 1
            else:
                self._ended = True
        return self._obs(), 0.0, self._ended, {"action_success": True}

    @property
    def steps_per_phase(self):
        return tuple(self._steps)

    def episode_metrics(self):
        fixed = self.task.episode_index % 2
        return {
            "success": float(fixed),
            "prop_fixed": float(fixed),
            "prop_fixed_strict": float(fixed),
            "num_initially_misplaced": 1.0,
            "num_fixed": float(fixed),
            "start_energy": 1.0,
            "end_energy": float(1 - fixed),
            "energy_prop": np.float64(1 - fixed),
            "prop_obj_seen": 0.5,
        }


class FakeAgent:
    """Walks ``k`` steps then says done, in each phase; records what it saw."""

    def __init__(self, k: int):
        self.k = k
        self.reset_obs = None
        self.acts = 0

    def reset(self, obs):
        self.reset_obs = obs
        self._count = 0
        self._phase = int(obs["phase"])

    def act(self, obs):
        if int(obs["phase"]) != self._phase:
            self._phase, self._count = int(obs["phase"]), 0
        self._count += 1
        self.acts += 1
        return DONE if self._count > self.k else 0


def test_run_episode_counts_steps_and_reports_metrics():
    sim, agent = FakeSim(max_steps=(6, 8)), FakeAgent(k=2)
    task = fake_keys(2)[1].make()  # episode_index 1 -> success
    record = run_episode(sim, agent, task)
    assert agent.reset_obs is not None and agent.acts == 6
    assert record["steps_walkthrough"] == 3 and record["steps_unshuffle"] == 3
    assert record["success"] == 1.0 and record["prop_obj_seen"] == 0.5
    assert record["wall_s"] >= 0.0 and isinstance(record["wall_s"], float)


def test_run_episode_phase_budget_ends_episode():
    sim, agent = FakeSim(max_steps=(3, 4)), FakeAgent(k=100)
    record = run_episode(sim, agent, fake_keys(1)[0].make())
    assert (record["steps_walkthrough"], record["steps_unshuffle"]) == (3, 4)


def test_run_episode_step_limit():
    class NeverDone(FakeSim):
        def step(self, action):
            obs, r, _done, info = super().step(0)
            self._ended = False
            return obs, r, False, info

    with pytest.raises(RuntimeError, match="did not end after 10 steps"):
        run_episode(NeverDone(max_steps=(1000, 1000)), FakeAgent(k=1), None, step_limit=10)


def test_run_episode_rejects_clashing_metric_names():
    class Clash(FakeSim):
        def episode_metrics(self):
            return {**super().episode_metrics(), "episode": 3.0}

    with pytest.raises(ValueError, match="clash"):
        run_episode(Clash(), FakeAgent(k=1), fake_keys(1)[0].make())


class ReportingAgent(FakeAgent):
    """Reports what it found; it holds no ground truth to score that with."""

    def episode_record(self):
        return {"found": self.acts, "failure_rearrange": 0}


def test_the_evaluation_scores_what_the_agent_reported():
    """``score`` gets the agent and the task after the episode; its fields follow the agent's."""
    task = fake_keys(2)[1].make()
    seen = []

    def score(agent, task):
        seen.append((agent.acts, task))
        return {"precision": 0.5, "failure_missed": 1}

    agent = ReportingAgent(k=2)
    record = run_episode(FakeSim(), agent, task, score=score)
    assert seen == [(6, task)], "once, after the last step"
    keys = list(record)
    assert keys[keys.index("found") :][:4] == [
        "found",
        "failure_rearrange",
        "precision",
        "failure_missed",
    ]
    with pytest.raises(ValueError, match="clash with the agent's episode_record"):
        run_episode(FakeSim(), ReportingAgent(k=1), task, score=lambda a, t: {"found": 0})


def test_evaluate_passes_score_to_every_episode(tmp_path):
    def score(agent, task):
        return {"judged": task.episode_index}

    store = EpisodeStore(tmp_path / "episodes.jsonl")
    records = _evaluate(store, fake_keys(3), score=score)
    assert [r["judged"] for r in records] == [0, 1, 2]


def _evaluate(store, keys, factory=None, **kwargs):
    sim = FakeSim()
    factory = factory or (lambda sim, task: FakeAgent(k=1 + task.episode_index))
    return evaluate(
        sim=sim,
        agent_factory=factory,
        task_keys=keys,
        store=store,
        agent_config={"name": "fake", "k": "1+episode"},
        progress=False,
        **kwargs,
    )


def test_evaluate_record_fields(tmp_path):
    keys = fake_keys(3)
    store = EpisodeStore(tmp_path / "episodes.jsonl")
    records = _evaluate(store, keys, extra_fields={"env": {"width": 224}})
    assert [r["id"] for r in records] == [k.id for k in keys]
    rec = records[2]
    assert rec["id"] == "val/kitchen/1/2"
    assert rec["split"] == "val"
    assert rec["scene"] == "kitchen/1"
    assert (rec["room_type"], rec["scene_index"], rec["scene_seed"]) == ("kitchen", 1, 1001)
    assert rec["episode"] == 2
    assert rec["agent"] == {"name": "fake", "k": "1+episode"}
    assert rec["env"] == {"width": 224}
    assert (rec["steps_walkthrough"], rec["steps_unshuffle"]) == (4, 4)
    assert rec["wall_s"] >= 0.0
    expected_metrics = {
        "success",
        "prop_fixed",
        "prop_fixed_strict",
        "num_initially_misplaced",
        "num_fixed",
        "start_energy",
        "end_energy",
        "energy_prop",
        "prop_obj_seen",
    }
    assert expected_metrics <= set(rec)
    # What is on disk is what was returned.
    on_disk = [json.loads(line) for line in store.path.read_text().splitlines()]
    assert on_disk == records


class Crash(RuntimeError):
    pass


def test_resume_after_crash_no_loss_no_duplicates(tmp_path):
    keys = fake_keys(5)
    path = tmp_path / "episodes.jsonl"
    built = []

    def crashing_factory(sim, task):
        if len(built) == 3:
            raise Crash("simulated crash during episode 4")
        built.append(task)
        return FakeAgent(k=1)

    with pytest.raises(Crash):
        _evaluate(EpisodeStore(path), keys, factory=crashing_factory)
    assert len(path.read_text().splitlines()) == 3

    rebuilt = []

    def factory(sim, task):
        rebuilt.append(task)
        return FakeAgent(k=1)

    records = _evaluate(EpisodeStore(path), keys, factory=factory)
    assert len(rebuilt) == 2  # only the two unfinished episodes ran
    assert [t.episode_index for t in rebuilt] == [keys[3].episode_index, keys[4].episode_index]
    ids = [json.loads(line)["id"] for line in path.read_text().splitlines()]
    assert len(ids) == 5 and len(set(ids)) == 5
    assert set(ids) == {k.id for k in keys}
    assert [r["id"] for r in records] == [k.id for k in keys]

    # A third run has nothing left to do.
    again = []
    records2 = _evaluate(EpisodeStore(path), keys, factory=lambda s, t: again.append(t))
    assert again == [] and records2 == records
    assert len(path.read_text().splitlines()) == 5


def test_resume_after_crash_mid_write(tmp_path):
    keys = fake_keys(4)
    path = tmp_path / "episodes.jsonl"
    _evaluate(EpisodeStore(path), keys[:2])
    with open(path, "a") as f:  # the process died while writing episode 3
        f.write('{"id": "' + keys[2].id + '", "success"')
    with pytest.warns(RuntimeWarning, match="truncated"):
        store = EpisodeStore(path)
    records = _evaluate(store, keys)
    assert [r["id"] for r in records] == [k.id for k in keys]
    lines = path.read_text().splitlines()
    assert len(lines) == 4 and all(json.loads(line) for line in lines)


def test_on_record_and_summary_after_each_episode(tmp_path):
    keys = fake_keys(4)
    store = EpisodeStore(tmp_path / "episodes.jsonl")
    seen = []

    def on_record(record):
        # The store already holds the record when the callback runs.
        assert record["id"] in store.done_ids()
        recs = store.records()
        seen.append(summarize(recs, metric_names(recs))["episodes"])

    _evaluate(store, keys, on_record=on_record)
    assert seen == [1, 2, 3, 4]


def test_factory_receives_key_when_it_asks(tmp_path):
    keys = fake_keys(3)
    got = []

    def factory(sim, task, *, key):
        assert isinstance(sim, FakeSim)
        got.append(key.id)
        return FakeAgent(k=1)

    _evaluate(EpisodeStore(tmp_path / "e.jsonl"), keys, factory=factory)
    assert got == [k.id for k in keys]


def test_evaluate_rejects_duplicate_keys_and_bad_extra(tmp_path):
    keys = fake_keys(2)
    with pytest.raises(ValueError, match="duplicate"):
        _evaluate(EpisodeStore(tmp_path / "e.jsonl"), [keys[0], keys[1], keys[0]])
    with pytest.raises(ValueError, match="clash"):
        _evaluate(EpisodeStore(tmp_path / "e.jsonl"), keys, extra_fields={"scene": "x"})
    assert not (tmp_path / "e.jsonl").exists()


def test_record_episodes_stores_each_episode_once_as_it_comes(tmp_path):
    keys = fake_keys(3)
    store = EpisodeStore(tmp_path / "e.jsonl")

    def record(todo_keys):
        return lambda todo: [{"id": key.id} for key in todo_keys(todo)]

    twice = record(lambda todo: [todo[0], todo[0]])
    with pytest.raises(RuntimeError, match="not left to run"):
        record_episodes(twice, task_keys=keys, store=store, progress=False)
    assert [r["id"] for r in store.records()] == [keys[0].id]  # stored once, as it came
    with pytest.raises(RuntimeError, match="no record came for the episodes"):
        record_episodes(record(lambda todo: []), task_keys=keys, store=store, progress=False)
    records = record_episodes(record(reversed), task_keys=keys, store=store, progress=False)
    assert [r["id"] for r in records] == [k.id for k in keys]  # task_keys order
    assert [r["id"] for r in store.records()] == [keys[0].id, keys[2].id, keys[1].id]


def test_summary_of_evaluated_records(tmp_path):
    keys = fake_keys(5)  # episode_index 0,1,2,0,1 -> success 0,1,0,0,1
    records = _evaluate(EpisodeStore(tmp_path / "e.jsonl"), keys)
    names = metric_names(records)
    assert names[0] == "success"
    assert names[-3:] == ["steps_walkthrough", "steps_unshuffle", "wall_s"]
    assert not {"id", "split", "scene", "episode", "agent", "scene_index"} & set(names)
    summary = summarize(records, names)
    assert summary["episodes"] == 5
    assert set(summary["metrics"]) == set(names)
    assert summary["metrics"]["success"]["mean"] == pytest.approx(0.4)
    assert summary["metrics"]["success"]["ci68"] == pytest.approx(math.sqrt(0.3 / 5))
    assert summary["metrics"]["prop_obj_seen"] == {"mean": 0.5, "ci68": 0.0}
    json.dumps(summary, allow_nan=False)  # strict JSON
    table = format_table(summary)
    lines = table.splitlines()
    assert lines[0].split() == ["metric", "mean", "±ci68"]
    assert any(line.split()[:2] == ["success", "0.4000"] for line in lines)
    assert lines[-1] == "episodes: 5"
    assert len({len(line) for line in lines[:-1]}) == 1  # aligned columns


def test_metric_names_order_and_nan_only_metrics():
    records = [
        {"id": "a", "episode": 0, "wall_s": 0.1, "success": 1.0, "energy_prop": None},
        {
            "id": "b",
            "episode": 1,
            "wall_s": 0.2,
            "success": 0.0,
            "energy_prop": None,
            "note": "text",
            "steps_walkthrough": 4,
            "num_fixed": True,
        },
    ]
    names = metric_names(records)
    assert names == ["success", "energy_prop", "num_fixed", "steps_walkthrough", "wall_s"]
    assert metric_names(records, exclude=["energy_prop"])[:2] == ["success", "num_fixed"]
    summary = summarize(records, names)
    assert summary["metrics"]["energy_prop"] == {"mean": None, "ci68": None}
    assert "n/a" in format_table(summary)
