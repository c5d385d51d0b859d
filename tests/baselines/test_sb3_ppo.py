"""algo=sb3_ppo: SB3 PPO within the budget, resume, the evaluation agent, option checks."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from baselines.sb3_ppo import SB3PPOAgent, resolve_options, train_sb3_ppo
from envs import ACTIONS, RearrangeSim, split_tasks
from mass_rl.budget import SimStepBudget

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
RES = 32
BUDGET = 200
# The env group's keys (configs/env/*.yaml), with phases short enough for episodes to end
# within the smoke budget, and bathrooms (the smallest scenes, the quickest resets).
ENV = {
    "width": 224,
    "height": 224,
    "fov_deg": 90,
    "max_steps_walkthrough": 10,
    "max_steps_unshuffle": 15,
    "room_types": ["bathroom"],
    "episode_indices": None,
    "map": False,
}


def _algo(name: str = "sb3_ppo_smoke", **overrides) -> dict:
    with initialize_config_dir(version_base="1.3", config_dir=str(CONFIGS)):
        cfg = compose("train", overrides=[f"algo={name}"])
    return {**OmegaConf.to_container(cfg.algo, resolve=True), **overrides}


class _Recorder:
    """A torchrl-like logger that keeps what it is given."""

    def __init__(self):
        self.names: set[str] = set()

    def log_scalar(self, name: str, value: float, step: int) -> None:
        self.names.add(name)


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("sb3_ppo") / "run"
    budget, logger = SimStepBudget(BUDGET), _Recorder()
    metrics = train_sb3_ppo(
        _algo(width=RES, height=RES), out, budget=budget, logger=logger, progress=False, env_cfg=ENV
    )
    return out, budget, metrics, logger


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_configs_compose_and_pass_the_checks():
    algo, _ = resolve_options(_algo("sb3_ppo"))
    assert algo["seed"] == 0 and (algo["width"], algo["height"]) == (64, 64)
    for preset in sorted((CONFIGS / "env").glob("*.yaml")):
        resolve_options(_algo(), OmegaConf.to_container(OmegaConf.load(preset)))


def test_smoke_spends_the_budget_exactly(smoke):
    out, budget, metrics, logger = smoke
    assert budget.used == BUDGET == metrics["sim_steps"] and metrics["unspent_sim_steps"] == 0
    # 6 rollouts of 32 steps are trained on; the last 8 steps are spent and dropped.
    assert metrics["updates"] == BUDGET // 32 and not metrics["resumed"]
    assert json.loads((out / "metrics.json").read_text()) == metrics
    assert json.loads((out / "last.json").read_text())["sim_steps"] == BUDGET
    assert (out / "learning_curve.png").stat().st_size > 0 and (out / "last.zip").is_file()
    rows = _rows(out / "progress.csv")
    assert len(rows) == metrics["episodes"] >= 1
    steps = [int(row["sim_steps"]) for row in rows]
    assert steps == sorted(steps) and steps[-1] <= BUDGET
    assert metrics["mean_episode_return"] is not None and metrics["wall_s"] > 0
    assert {"sb3_ppo/train/loss", "sb3_ppo/sim_steps"} <= logger.names


def test_several_envs_leave_fewer_steps_than_envs_unspent(tmp_path):
    budget = SimStepBudget(101)
    algo = _algo(width=RES, height=RES, workers=2, vec_env="dummy", n_steps=16)
    metrics = train_sb3_ppo(algo, tmp_path, budget=budget, progress=False, env_cfg=ENV)
    assert budget.used == metrics["sim_steps"] == 100 and budget.remaining == 1
    assert metrics["updates"] == 100 // 32


def test_resume_counts_every_step_once(smoke, tmp_path):
    first, _, before, _ = smoke
    out = tmp_path / "run"
    shutil.copytree(first, out)
    with open(out / "progress.csv", "a") as f:  # episodes of a killed run, the last one cut
        f.write(f"{BUDGET + 7},-1.0,9,0.0,0.0\n{BUDGET + 9},-2.")
    budget = SimStepBudget(BUDGET + 100)
    algo = _algo(width=RES, height=RES, checkpoint_every=1)  # it may change on resume
    metrics = train_sb3_ppo(algo, out, budget=budget, progress=False, env_cfg=ENV)
    assert metrics["resumed"] and metrics["resumed_from_sim_steps"] == BUDGET
    assert budget.used == metrics["sim_steps"] == BUDGET + 100
    assert metrics["sim_steps_this_run"] == 100
    assert metrics["updates"] == before["updates"] + 100 // 32
    assert json.loads((out / "last.json").read_text())["sim_steps"] == BUDGET + 100
    rows = _rows(out / "progress.csv")
    assert rows[: before["episodes"]] == _rows(first / "progress.csv")
    assert len(rows) == metrics["episodes"]


def test_resume_refuses_a_smaller_budget_or_other_options(smoke, tmp_path):
    out = smoke[0]
    algo = _algo(width=RES, height=RES)
    with pytest.raises(ValueError, match="already used 200 simulator steps"):
        train_sb3_ppo(algo, out, budget=SimStepBudget(100), progress=False, env_cfg=ENV)
    with pytest.raises(ValueError, match="algo.lr"):
        train_sb3_ppo(
            {**algo, "lr": 1e-3}, out, budget=SimStepBudget(300), progress=False, env_cfg=ENV
        )
    with pytest.raises(ValueError, match="env.max_steps_unshuffle"):
        env = {**ENV, "max_steps_unshuffle": 20}
        train_sb3_ppo(algo, out, budget=SimStepBudget(300), progress=False, env_cfg=env)


def test_agent_acts_on_a_simulator_observation(smoke):
    out = smoke[0]
    task = split_tasks("val")[0].make()
    sim = RearrangeSim(width=RES, height=RES)
    try:
        obs = sim.reset(task)
        agent = SB3PPOAgent.load(out / "last.zip", seed=3)
        agent.reset(obs)
        actions = [agent.act(obs) for _ in range(8)]
        assert all(isinstance(a, int) and 0 <= a < len(ACTIONS) for a in actions)
        agent.reset(obs)  # the same seed, the same actions
        assert [agent.act(obs) for _ in range(8)] == actions
        greedy = SB3PPOAgent.load(out, deterministic=True)  # the output_dir works too
        assert len({greedy.act(obs) for _ in range(3)}) == 1
        obs, *_ = sim.step(actions[0])
        assert 0 <= agent.with_seed(4).act(obs) < len(ACTIONS)
    finally:
        sim.close()
    wide = RearrangeSim(width=RES + 8, height=RES)
    try:
        with pytest.raises(ValueError, match=f"trained on {RES}x{RES} images"):
            agent.act(wide.reset(task))
    finally:
        wide.close()
    with pytest.raises(FileNotFoundError, match="no SB3 PPO checkpoint"):
        SB3PPOAgent.load(out / "missing.zip")


@pytest.mark.parametrize(
    ("algo", "env", "match"),
    [
        ({"n_stpes": 32}, {}, "n_stpes.*valid: name, seed"),
        ({"n_steps": 0}, {}, r"algo.n_steps must be >= 1"),
        ({"width": 8}, {}, r"algo.width must be in 16..1024"),
        ({"batch_size": 1000}, {}, r"algo.batch_size must be in 2..32"),
        ({"lr": -1.0}, {}, r"algo.lr must be in \(0"),
        ({"workers": True}, {}, "algo.workers must be an integer"),
        ({"vec_env": "ray"}, {}, "algo.vec_env must be one of subproc, dummy"),
        ({"name": "ppo"}, {}, "algo.name"),
        ({}, {"room_types": ["garage"]}, "env.room_types.*garage"),
        ({}, {"max_steps_unshuffle": 0}, "env.max_steps_unshuffle"),
        ({}, {"map": True}, "env.map"),
        ({}, {"renderer": "egl"}, "unknown env option.*renderer"),
    ],
)
def test_bad_options_fail_before_any_work(algo, env, match, tmp_path):
    out = tmp_path / "run"
    with pytest.raises(ValueError, match=match):
        train_sb3_ppo(
            {**_algo(), **algo},
            out,
            budget=SimStepBudget(100),
            progress=False,
            env_cfg={**ENV, **env},
        )
    assert not out.exists()


def test_a_budget_below_one_step_per_env_fails(tmp_path):
    with pytest.raises(ValueError, match="fewer than algo.workers=2"):
        train_sb3_ppo(_algo(workers=2), tmp_path, budget=SimStepBudget(1), progress=False)
