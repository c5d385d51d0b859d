"""Tests for evaluate.py: the Hydra config, its validation and a resumed run."""

from __future__ import annotations

import json
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import MissingConfigException
from omegaconf import OmegaConf

import evaluate
from evaluate import AGENTS, ConfigError, episode_seed, run, validate_config

CONFIGS = str(Path(evaluate.__file__).resolve().parent / "configs")


def _compose(overrides=(), **kwargs):
    with initialize_config_dir(version_base="1.3", config_dir=CONFIGS):
        return compose("config", overrides=list(overrides), **kwargs)


def test_compose_random_val():
    cfg = _compose(["agent=random", "split=val", "episodes=3"])
    assert cfg.agent.name == "random"
    assert cfg.agent.seed == cfg.seed == 0
    assert cfg.split == "val"
    assert cfg.episodes == 3
    assert cfg.output_dir == "outputs/eval/random_val"
    assert OmegaConf.to_container(cfg.env) == {
        "width": 224,
        "height": 224,
        "fov_deg": 90,
        "max_steps_walkthrough": 250,
        "max_steps_unshuffle": 500,
        "room_types": None,
        "episode_indices": None,
        "map": False,
    }
    validate_config(cfg, available=3)


def test_compose_defaults():
    cfg = _compose()
    assert cfg.agent.name == "expert"
    assert cfg.episodes == 100
    assert cfg.output_dir == "outputs/eval/expert_val"
    assert _compose(["seed=7", "agent=random"]).agent.seed == 7


def test_hydra_does_not_chdir_and_runs_under_outputs_hydra():
    cfg = _compose(return_hydra_config=True)
    assert cfg.hydra.job.chdir is False
    assert str(cfg.hydra.run.dir).startswith("outputs/hydra/")
    assert str(cfg.hydra.sweep.dir).startswith("outputs/hydra/")


def test_every_agent_config_is_registered():
    names = {p.stem for p in (Path(CONFIGS) / "agent").glob("*.yaml")}
    assert names == set(AGENTS)
    for name in names:
        assert _compose([f"agent={name}"]).agent.name == name
    assert AGENTS["expert"].privileged and not AGENTS["random"].privileged


def test_unknown_agent_group_lists_valid_ones():
    with pytest.raises(MissingConfigException, match="expert"):
        _compose(["agent=nonexistent"])


@pytest.mark.parametrize(
    "override, match",
    [
        ("episodes=0", r"episodes=0 is out of range: split 'val' has 3 episodes; use 1 <= "),
        ("episodes=4", "episodes=4 is out of range"),
        ("episodes=-1", "out of range"),
        ("episodes=abc", "episodes must be an integer"),
        ("episodes=true", "episodes must be an integer"),
        ("split=dev", "split='dev' is not a split; choose one of train, val, test"),
        (
            "agent.name=maas",
            "unknown agent 'maas'; valid agents: expert, mass, ppo, random, sb3_ppo",
        ),
        ("output_dir=''", "output_dir must not be empty"),
        ("env.width=0", "env.width must be >= 1"),
        ("env.max_steps_unshuffle=1.5", "env.max_steps_unshuffle must be an integer"),
        ("env.fov_deg=180", "fov_deg"),
    ],
)
def test_validate_config_rejects(override, match):
    cfg = _compose(["agent=random", "episodes=3", override])
    with pytest.raises(ValueError, match=match) as info:
        validate_config(cfg, available=3)
    assert isinstance(info.value, ConfigError)


@pytest.mark.parametrize(
    "overrides, match",
    [
        (["+agent.matching=colour"], r"agent.matching must be one of color, features, got"),
        (
            ["+agent.matching=features", "+agent.feature_checkpoint=nowhere.pt"],
            r"agent.feature_checkpoint 'nowhere.pt' is not a file",
        ),
        (
            ["+agent.matching=features", "+agent.feature_max_cost=-1"],
            r"agent.feature_max_cost must be a cosine distance >= 0 or null \(no gate\), got -1",
        ),
    ],
)
def test_validate_config_rejects_a_bad_matching(overrides, match):
    cfg = _compose(["agent=mass", "episodes=3", *overrides])
    with pytest.raises(ConfigError, match=match):
        validate_config(cfg, available=3)


def test_feature_matching_builds_a_feature_memory_and_its_matcher():
    from mass_rl.rearrange import FeatureDistance

    cfg = _compose(["agent=mass", "perception=gt", "+agent.matching=features", "episodes=3"])
    validate_config(cfg, available=3)
    memory, matcher = evaluate._matching(cfg.agent)
    assert isinstance(matcher.cost, FeatureDistance) and matcher.cost.memory is memory
    assert matcher.max_cost == 0.5
    ungated = _compose(["agent=mass", "+agent.matching=features", "+agent.feature_max_cost=null"])
    assert evaluate._matching(ungated.agent)[1].max_cost is None
    assert evaluate._matching(_compose(["agent=mass"]).agent) == (None, None)


def test_episode_seed_is_stable_and_distinct():
    # sha256-based, so it does not change between processes (unlike hash()).
    assert episode_seed(0, "val/kitchen/0/3") == episode_seed(0, "val/kitchen/0/3")
    assert episode_seed(0, "val/kitchen/0/3") != episode_seed(0, "val/kitchen/0/4")
    assert episode_seed(5, "x") == (episode_seed(0, "x") + 5) % 2**32
    assert 0 <= episode_seed(2**40, "x") < 2**32


# --- an end-to-end run of evaluate.run with fakes for envs ----------------------------------


class _Key:
    def __init__(self, i):
        self.split, self.room_type, self.scene_index = "val", "bedroom", i // 2
        self.scene_seed, self.episode_index = 100 + i // 2, i % 2
        self.id = f"val/bedroom/{self.scene_index}/{self.episode_index}"

    def make(self):
        return {"episode_index": self.episode_index}


class _Sim:
    action_names = ("move_ahead", "done")
    instances = []

    def __init__(self, **kwargs):
        self.kwargs = kwargs
        self.closed = False
        _Sim.instances.append(self)

    def reset(self, task):
        self.task, self._steps, self._phase = task, [0, 0], 0
        return {"phase": np.array(0)}

    def step(self, action):
        self._steps[self._phase] += 1
        ended = False
        if action == 1:
            ended = self._phase == 1
            self._phase = 1
        return {"phase": np.array(self._phase)}, 0.0, ended, {}

    @property
    def steps_per_phase(self):
        return tuple(self._steps)

    def episode_metrics(self):
        ok = float(self.task["episode_index"])
        return {"success": ok, "prop_fixed_strict": ok, "energy_prop": float("nan")}

    def close(self):
        self.closed = True


class _RandomAgent:
    def __init__(self, *, num_actions, seed):
        self.num_actions, self.seed = num_actions, seed

    def reset(self, obs):
        self.rng = np.random.default_rng(self.seed)

    def act(self, obs):
        return int(self.rng.integers(self.num_actions))


@pytest.fixture
def fake_random_agent(monkeypatch):
    module = types.ModuleType("envs.agents")
    module.RandomAgent = _RandomAgent
    monkeypatch.setitem(sys.modules, "envs.agents", module)
    _Sim.instances.clear()


# The fakes (and the monkeypatched ``envs.agents``) exist in this process only: no workers.
IN_PROCESS = "launcher.workers=1"


def _run(cfg, n_keys=4):
    return run(
        OmegaConf.merge(cfg, OmegaConf.from_dotlist([IN_PROCESS])),
        split_tasks=lambda split: [_Key(i) for i in range(n_keys)],
        make_sim=_Sim,
        progress=False,
    )


def _taken(caplog) -> str:
    """The log text so far, cleared (as ``capsys.readouterr`` does for output)."""
    text = caplog.text
    caplog.clear()
    return text


def test_run_writes_contract_and_resumes(tmp_path, capsys, caplog, fake_random_agent):
    caplog.set_level("INFO", logger="evaluate")
    out = tmp_path / "eval"
    cfg = _compose(["agent=random", "episodes=2", f"output_dir={out}"])
    summary = _run(cfg)
    sim = _Sim.instances[-1]
    assert sim.kwargs == {
        "width": 224,
        "height": 224,
        "fov_deg": 90.0,
        "max_steps": (250, 500),
        "privileged": False,
    }
    assert sim.closed
    first, log = capsys.readouterr().out, _taken(caplog)
    assert "resuming" not in log and "0 resumed, 2 run now" in log
    assert "success" in first and "episodes: 2" in first  # the table: the output

    lines = (out / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == 2
    rec = json.loads(lines[1])
    assert rec["id"] == "val/bedroom/0/1"
    assert rec["split"] == "val" and rec["scene"] == "bedroom/0" and rec["episode"] == 1
    assert rec["agent"] == {"name": "random", "seed": 0}
    assert rec["env"]["width"] == 224
    assert rec["energy_prop"] is None  # NaN is stored as null
    assert {"steps_walkthrough", "steps_unshuffle", "wall_s"} <= set(rec)
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk == summary
    assert on_disk["episodes"] == 2
    assert on_disk["metrics"]["success"] == {"mean": 0.5, "ci68": 0.5}
    assert on_disk["metrics"]["energy_prop"] == {"mean": None, "ci68": None}

    # Rerun with more episodes: the two finished ones are skipped.
    summary = _run(_compose(["agent=random", "episodes=4", f"output_dir={out}"]))
    second = _taken(caplog)
    assert "resuming: 2 of 4 episodes already in" in second
    assert "2 resumed, 2 run now" in second
    ids = [json.loads(x)["id"] for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert len(ids) == 4 and len(set(ids)) == 4
    assert summary["episodes"] == 4

    # Fewer episodes than stored: the summary covers only the first N.
    summary = _run(_compose(["agent=random", "episodes=1", f"output_dir={out}"]))
    third = _taken(caplog)
    assert "3 more episodes beyond" in third
    assert summary["episodes"] == 1


def test_a_damaged_middle_line_is_a_clear_error(tmp_path, fake_random_agent):
    out = tmp_path / "eval"
    _run(_compose(["agent=random", "episodes=2", f"output_dir={out}"]))
    lines = (out / "episodes.jsonl").read_text().splitlines()
    (out / "episodes.jsonl").write_text(lines[0][:-5] + "\n" + lines[1] + "\n")
    with pytest.raises(ConfigError, match=r"episodes.jsonl:1: not a JSON line.*repair or delete"):
        _run(_compose(["agent=random", "episodes=2", f"output_dir={out}"]))


def test_run_refuses_to_mix_configurations(tmp_path, fake_random_agent):
    out = tmp_path / "eval"
    _run(_compose(["agent=random", "episodes=1", f"output_dir={out}"]))
    with pytest.raises(ConfigError, match="agent="):
        _run(_compose(["agent=random", "seed=1", "episodes=2", f"output_dir={out}"]))
    with pytest.raises(ConfigError, match="env="):
        _run(_compose(["agent=random", "env.width=64", "episodes=2", f"output_dir={out}"]))
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 1


def test_run_validates_before_building_anything(tmp_path, fake_random_agent):
    cfg = _compose(["agent=random", "episodes=5", f"output_dir={tmp_path / 'eval'}"])
    with pytest.raises(ConfigError, match="out of range"):
        _run(cfg, n_keys=4)
    assert _Sim.instances == []
    assert not (tmp_path / "eval").exists()


def test_random_agent_seeds_differ_per_episode(tmp_path, monkeypatch):
    seeds = []

    class Recording(_RandomAgent):
        def __init__(self, *, num_actions, seed):
            super().__init__(num_actions=num_actions, seed=seed)
            assert num_actions == len(_Sim.action_names)
            seeds.append(seed)

    module = types.ModuleType("envs.agents")
    module.RandomAgent = Recording
    monkeypatch.setitem(sys.modules, "envs.agents", module)
    _run(_compose(["agent=random", "seed=3", "episodes=3", f"output_dir={tmp_path}"]))
    ids = [_Key(i).id for i in range(3)]
    assert seeds == [episode_seed(3, i) for i in ids]


def test_mass_agent_configs_and_which_need_privileged_observations():
    spec = AGENTS["mass"]
    for perception, search, privileged in [
        ("gt", "frontier", True),
        ("learned", "oracle", True),
        ("learned", "frontier", False),
        ("learned", "random", False),
        ("learned", "learned", False),
        ("gt", "learned", True),
    ]:
        cfg = _compose(["agent=mass", f"perception={perception}", f"search={search}"])
        assert cfg.agent.perception.name == perception and cfg.agent.search.name == search
        assert spec.needs_privileged(cfg.agent) is privileged


def test_the_oracle_targets_both_places_of_each_moved_object_in_both_phases():
    from envs import split_tasks
    from evaluate import _build_mass
    from mass_rl.evaluation.ground_truth import ground_truth_changes, ground_truth_openables

    key = split_tasks("val")[0]
    task = key.make()
    agent = _build_mass(None, task, key, _compose(["agent=mass", "search=oracle"]).agent)
    moved, opened = ground_truth_changes(task), ground_truth_openables(task)
    places = [m.goal_position for m in moved] + [m.current_position for m in moved]
    expected = np.array(places + [o.position for o in opened])
    for phase in (0, 1):
        np.testing.assert_allclose(agent.search.targets[phase], expected)


def test_mass_agent_evaluates_and_records_what_it_found(tmp_path):
    cfg = _compose(
        [
            "agent=mass",
            "perception=gt",
            "search=oracle",
            "episodes=1",
            "env.width=48",
            "env.height=48",
            "figures=true",
            f"output_dir={tmp_path}",
        ]
    )
    summary = run(cfg, progress=False)
    assert [p.name for p in (tmp_path / "figures").iterdir()] == ["val_bedroom_2_24.png"]
    assert summary["episodes"] == 1
    for name in ("disagreements", "disagreement_recall", "failure_missed", "prop_fixed_strict"):
        assert name in summary["metrics"]
    record = json.loads((tmp_path / "episodes.jsonl").read_text().splitlines()[0])
    assert record["agent"]["search"]["name"] == "oracle" and isinstance(record["fixes"], list)
    # The agent's own fields, then the evaluation's ground-truth scores: the order records had
    # when the agent scored itself (issue 20), so tables keep their column order.
    fields = list(record)
    start = fields.index("disagreements")
    assert fields[start : start + 9] == [
        "disagreements",
        "fixes",
        "failure_rearrange",
        "failure_out_of_time",
        "disagreement_precision",
        "disagreement_recall",
        "disagreement_per_class",
        "failure_wrongly_flagged",
        "failure_missed",
    ]


CUSTOM = ["split=custom", "tasks.name=fresh", "tasks.scene_seeds=[100,101]",
          "tasks.room_types=[bedroom]", "tasks.episode_indices=[0,1]"]  # fmt: skip


def test_a_custom_task_set_runs_whole_labelled_by_its_name_and_resumes(
    tmp_path, caplog, fake_random_agent, monkeypatch
):
    from envs.tasks.splits import TaskKey

    monkeypatch.setattr(TaskKey, "make", lambda key: {"episode_index": key.episode_index})
    out = tmp_path / "eval"
    cfg = _compose(["agent=random", *CUSTOM, IN_PROCESS, f"output_dir={out}"])  # episodes=100
    assert run(cfg, make_sim=_Sim, progress=False)["episodes"] == 4
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert [r["id"] for r in records] == [
        "fresh/bedroom/100/0", "fresh/bedroom/100/1", "fresh/bedroom/101/0", "fresh/bedroom/101/1"
    ]  # fmt: skip
    assert {r["split"] for r in records} == {"fresh"}
    caplog.set_level("INFO", logger="evaluate")
    run(cfg, make_sim=_Sim, progress=False)
    assert "resuming: 4 of 4 episodes" in caplog.text


def test_split_tune_runs_the_tuning_set_of_train_tasks(tmp_path, fake_random_agent, monkeypatch):
    from envs.tasks.splits import TaskKey, tuning_tasks

    monkeypatch.setattr(TaskKey, "make", lambda key: {"episode_index": key.episode_index})
    out = tmp_path / "eval"
    cfg = _compose(["agent=random", "split=tune", "episodes=3", IN_PROCESS, f"output_dir={out}"])
    assert run(cfg, make_sim=_Sim, progress=False)["episodes"] == 3
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert [r["id"] for r in records] == [key.id for key in tuning_tasks()[:3]]


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        (["split=custom"], r"split=custom runs the tasks of tasks.scene_seeds=\[...\]"),
        ([*CUSTOM, "tasks.name=val"], "name that is not train, val, test"),
        ([*CUSTOM, "tasks.episode_indices=[60]"], r"episode indices \[60\] are outside 0..49"),
        ([*CUSTOM, "tasks.room_types=[attic]"], r"unknown room type\(s\) \['attic'\]"),
    ],
)
def test_a_bad_custom_task_set_is_a_config_error(tmp_path, overrides, match):
    cfg = _compose(["agent=random", *overrides, f"output_dir={tmp_path}"])
    with pytest.raises(ConfigError, match=match):
        run(cfg, make_sim=_Sim, progress=False)
