"""Imitation: the dataset (deterministic, resumable after a kill) and a smoke BC run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from tensordict import TensorDict

from mass_rl.budget import SimStepBudget
from mass_rl.search import load_search_checkpoint
from mass_rl.search.dataset import CollectionConfig, collect_dataset, load_dataset
from mass_rl.search.imitation import train_bc

ROOT = Path(__file__).resolve().parents[3]
SMALL = CollectionConfig(width=48, height=48, explore_steps=(30, 30), goals_per_phase=3)


def _samples(root: Path, episodes) -> TensorDict:
    return load_dataset(root, episodes, root.parent / "storage")[:]


def test_collection_charges_its_steps_and_labels_every_sample(tmp_path):
    budget = SimStepBudget(100_000)
    episodes = collect_dataset(SMALL, tmp_path / "eps", maps=8, budget=budget, progress=False)
    data = _samples(tmp_path / "eps", episodes)
    assert len(data) >= 8 and budget.used > 0
    assert torch.allclose(data["expert"].sum((-1, -2)), torch.ones(len(data)))
    assert not (data["expert"] > 0)[~data["mask"]].any(), "labels only on reachable cells"
    assert set(data["phase"].tolist()) == {0, 1}
    with pytest.raises(ValueError, match="other settings"):
        collect_dataset(
            CollectionConfig(width=48, height=48, seed=1),
            tmp_path / "eps",
            maps=8,
            budget=budget,
            progress=False,
        )


def test_collection_resumes_after_a_kill_to_the_same_dataset(tmp_path):
    """A collection killed mid-way and rerun equals one run without interruption."""
    script = textwrap.dedent(
        f"""
        from pathlib import Path
        from mass_rl.budget import SimStepBudget
        from mass_rl.search.dataset import CollectionConfig, collect_dataset
        config = CollectionConfig(width=48, height=48, explore_steps=(30, 30), goals_per_phase=3)
        collect_dataset(config, Path({str(tmp_path / "killed")!r}), maps=40,
                        budget=SimStepBudget(10**6), progress=False)
        """
    )
    process = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT, start_new_session=True)
    deadline = time.monotonic() + 120
    while not (tmp_path / "killed" / "000001" / "meta.json").exists():
        assert time.monotonic() < deadline and process.poll() is None, "collection did not start"
        time.sleep(0.2)
    os.killpg(process.pid, signal.SIGKILL)  # the driver and its worker
    process.wait()
    done_before = sorted(p.name for p in (tmp_path / "killed").glob("0*"))
    assert done_before and len(done_before) < 6, "killed part-way"

    resumed = collect_dataset(
        SMALL, tmp_path / "killed", maps=20, budget=SimStepBudget(10**6), progress=False
    )
    fresh = collect_dataset(
        SMALL, tmp_path / "fresh", maps=20, budget=SimStepBudget(10**6), progress=False
    )
    assert resumed == fresh
    a, b = _samples(tmp_path / "killed", resumed), _samples(tmp_path / "fresh", fresh)
    assert (a == b).all(), "the same samples, bit for bit"


def _smoke_cfg(**overrides) -> dict:
    with initialize_config_dir(version_base="1.3", config_dir=str(ROOT / "configs")):
        cfg = compose("train", overrides=["algo=bc_smoke"])
    algo = OmegaConf.to_container(cfg.algo, resolve=True)
    algo.update(overrides)
    return algo


def test_smoke_training_loss_falls_and_resumes(tmp_path):
    cfg = _smoke_cfg(epochs=12, checkpoint_every=6, width=48, height=48)
    seen = {}

    def validate(checkpoint, out, algo_cfg):
        seen["checkpoint"] = checkpoint
        return {
            "episodes": 1,
            "metrics": {
                n: {"mean": 0.5, "ci68": 0.0}
                for n in ("prop_fixed_strict", "success", "prop_fixed")
            },
        }

    metrics = train_bc(
        cfg, tmp_path, budget=SimStepBudget(10**6), progress=False, validate=validate
    )
    history = torch.load(tmp_path / "last.pt", weights_only=True)["history"]
    losses = [loss for _, loss in history["train"]]
    assert len(losses) == metrics["steps"] > 10
    assert sum(losses[-4:]) / 4 < sum(losses[:4]) / 4, "the loss falls"
    assert metrics["sim_steps_total"] == metrics["sim_steps"] + metrics["segmenter_sim_steps"]
    assert metrics["val_prop_fixed_strict"] == 0.5 and seen["checkpoint"].is_file()
    assert (tmp_path / "learning_curve.png").stat().st_size > 0
    net, extra = load_search_checkpoint(tmp_path / "search.pt")
    assert extra["metrics"]["maps"] == metrics["maps"]

    # Rerun from the last checkpoint: nothing left to train, the same weights.
    again = train_bc(cfg, tmp_path, budget=SimStepBudget(10**6), progress=False)
    assert again["steps"] == metrics["steps"] and again["sim_steps"] == metrics["sim_steps"]
    net2, _ = load_search_checkpoint(tmp_path / "search.pt")
    for p, q in zip(net.parameters(), net2.parameters(), strict=True):
        assert torch.equal(p, q)


def test_a_dagger_round_collects_with_the_learned_policy(tmp_path):
    config = CollectionConfig(
        width=48,
        height=48,
        explore_steps=(30, 30),
        goals_per_phase=2,
        weights={"learned": 1.0},
        policy="checkpoints/search.pt",
    )
    episodes = collect_dataset(
        config, tmp_path / "eps", maps=2, budget=SimStepBudget(10**5), progress=False
    )
    data = _samples(tmp_path / "eps", episodes)
    assert len(data) >= 2 and data["behaviour"].eq(0).all(), "every goal chosen by 'learned'"


@pytest.mark.parametrize(
    ("behaviour", "match"),
    [({"greedy": 1.0}, "algo.behaviour"), ({"learned": 1.0}, "behaviour_checkpoint")],
)
def test_bad_behaviour_is_refused_before_any_work(tmp_path, behaviour, match):
    with pytest.raises(ValueError, match=match):
        train_bc(_smoke_cfg(behaviour=behaviour), tmp_path, budget=SimStepBudget(10))
    assert not (tmp_path / "dataset").exists()
