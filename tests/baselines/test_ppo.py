"""algo=ppo: a smoke run to the exact budget, its checkpoint played by evaluate.py agent=ppo."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

import evaluate
import train
from baselines.ppo import PPOAgent, ppo_modules
from envs import ACTIONS, RearrangeSim, split_tasks

CONFIGS = str(Path(__file__).resolve().parents[2] / "configs")
BUDGET = 150  # 2 batches of 64 and a last one of 22


def _compose(config: str, *overrides: str):
    with initialize_config_dir(version_base="1.3", config_dir=CONFIGS):
        return compose(config, overrides=list(overrides))


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo") / "run"
    cfg = _compose(
        "train", "algo=ppo_smoke", "env=easy", f"budget.sim_steps={BUDGET}", f"output_dir={out}"
    )
    return out, train.run(cfg, algo="ppo", progress=False)


def test_smoke_spends_the_budget_exactly_and_writes_its_outputs(smoke):
    out, metrics = smoke
    assert metrics["sim_steps"] == BUDGET and metrics["iterations"] == 3
    assert json.loads((out / "metrics.json").read_text())["sim_steps"] == BUDGET
    rows = [json.loads(line) for line in (out / "curve.jsonl").read_text().splitlines()]
    assert [row["sim_steps"] for row in rows] == [64, 128, 150]
    assert "val_prop_fixed_strict" in rows[-1] and (out / "val" / str(BUDGET)).is_dir()
    assert (out / "learning_curve.png").stat().st_size > 0


def test_evaluate_plays_the_checkpoint(smoke, tmp_path):
    out, _ = smoke
    cfg = _compose(
        "config", "agent=ppo", f"agent.checkpoint={out / 'policy.pt'}", "env=easy",
        "episodes=1", f"output_dir={tmp_path}",
    )  # fmt: skip
    summary = evaluate.run(cfg, progress=False)
    assert summary["episodes"] == 1 and "episode_return" in summary["metrics"]


def test_agent_acts_with_its_seed_and_refuses_another_image_size(smoke):
    out, _ = smoke
    sim = RearrangeSim(width=64, height=64)
    try:
        obs = sim.reset(split_tasks("val")[0].make())
        actions = []
        for _ in range(2):
            agent = PPOAgent(checkpoint=out / "policy.pt", sim=sim, seed=3)
            agent.reset(obs)
            actions.append([agent.act(obs) for _ in range(5)])
        assert actions[0] == actions[1] and all(0 <= a < len(ACTIONS) for a in actions[0])
    finally:
        sim.close()
    small = RearrangeSim(width=48, height=48)
    try:
        with pytest.raises(ValueError, match="env.width=64 env.height=64"):
            PPOAgent(checkpoint=out / "policy.pt", sim=small)
    finally:
        small.close()


def test_bad_checkpoints_and_options_are_refused(tmp_path):
    empty = tmp_path / "empty.pt"
    empty.write_bytes(b"")
    sim = RearrangeSim(width=64, height=64)
    try:
        with pytest.raises(ValueError, match="not a readable checkpoint"):
            PPOAgent(checkpoint=empty, sim=sim)
    finally:
        sim.close()
    cfg = _compose("train", "algo=ppo_smoke", "algo.width=20", f"output_dir={tmp_path}")
    with pytest.raises(ValueError, match="algo.width must be >= 36"):
        train.run(cfg, algo="ppo", progress=False)


def test_the_network_reads_the_env_observations():
    modules = ppo_modules(width=64, height=64, hidden=8)
    from envs import RearrangeEnv

    env = RearrangeEnv(split="val", width=64, height=64)
    try:
        td = env.reset()
        td["is_init"] = torch.tensor([True])
        td["recurrent_state"] = torch.zeros(1, 8)
        out = modules.actor(td)
        assert out["logits"].shape == (len(ACTIONS),) and 0 <= int(out["action"]) < len(ACTIONS)
    finally:
        env.close()


def test_map_variant_trains_and_plays_with_the_compact_map(tmp_path):
    from baselines.ppo_core import read_policy_checkpoint

    cfg = _compose(
        "train", "algo=ppo_smoke", "env=easy", "env.map=true", "budget.sim_steps=64",
        f"output_dir={tmp_path}",
    )  # fmt: skip
    metrics = train.run(cfg, algo="ppo", progress=False)
    assert metrics["sim_steps"] == 64 and "val_prop_fixed_strict" in metrics  # played by PPOAgent
    extra = read_policy_checkpoint(tmp_path / "policy.pt")["extra"]
    assert extra["map_options"]["segmenter"] == "checkpoints/segmenter.pt"
    weights = read_policy_checkpoint(tmp_path / "policy.pt")["model"]
    assert any(".map." in key for key in weights)  # the map encoder was trained


def test_segmenter_encoder_is_frozen_and_in_eval_mode(tmp_path):
    from baselines.ppo_core import read_policy_checkpoint
    from mass_rl.perception.learned import load_checkpoint

    cfg = _compose(
        "train", "algo=ppo_smoke", "env=easy", "algo.encoder=segmenter", "budget.sim_steps=32",
        "algo.frames_per_worker=32", "algo.val_episodes=1", f"output_dir={tmp_path}",
    )  # fmt: skip
    assert train.run(cfg, algo="ppo", progress=False)["sim_steps"] == 32
    weights = read_policy_checkpoint(tmp_path / "policy.pt")["model"]
    shipped = load_checkpoint("checkpoints/segmenter.pt")[0].state_dict()
    frozen = {k.split("backbone.", 1)[1]: v for k, v in weights.items() if ".backbone." in k}
    assert frozen and all(torch.equal(v, shipped[k]) for k, v in frozen.items())
    with pytest.raises(ValueError, match="algo.encoder must be one of scratch, segmenter"):
        train.run(
            _compose("train", "algo=ppo_smoke", "algo.encoder=resnet"), algo="ppo", progress=False
        )
