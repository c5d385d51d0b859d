"""The shared PPO loop: options, exact budgets, CartPole learning, resume after a kill."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from baselines.cartpole import train_cartpole
from baselines.ppo_core import PPOSettings, _FrameCounting, read_policy_checkpoint
from mass_rl.budget import BudgetShares, SimStepBudget

ROOT = Path(__file__).resolve().parents[2]
# CartPole at one worker of 256 steps, checkpoint every batch: seconds a run.
SMALL = {"workers": 1, "frames_per_worker": 256, "minibatches": 2, "checkpoint_every": 1}


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"frames_per_worker": 100, "sequence_length": 32}, "must divide"),
        ({"minibatches": 3}, "minibatches"),
        ({"epochs": 0}, "epochs"),
        ({"gamma": 1.5}, "gamma"),
        ({"learning_rate": 1e-3}, "unknown algo option"),
    ],
)
def test_bad_settings_are_named(options, match):
    with pytest.raises(ValueError, match=match):
        PPOSettings.from_options(options)


def test_frame_counting_ends_exactly_at_the_budget():
    counting = _FrameCounting(PPOSettings(workers=2, frames_per_worker=64, sequence_length=32))
    assert counting.plan(SimStepBudget(1000)) == (2, 64)
    assert counting.plan(SimStepBudget(100)) == (2, 50)  # the last batch, split evenly
    assert counting.plan(SimStepBudget(101)) == (1, 101)  # or on one worker
    assert counting.plan(SimStepBudget(5, used=5)) is None


def test_budget_shares_are_shared_across_processes():
    shares = BudgetShares(11, 2, used=[1, 0])
    assert shares.limits == [6, 5] and shares.used == 1
    slot = shares.slot(1)
    slot.spend(5)
    assert shares.used == 6 and slot.remaining == 0
    with pytest.raises(ValueError, match="entries"):
        BudgetShares(10, 2, used=[1])


def test_cartpole_trains_to_the_budget(tmp_path):
    metrics = train_cartpole(tmp_path, frames=1000, **SMALL)
    assert metrics["sim_steps"] == 1000 and metrics["iterations"] == 4  # 3 x 256 + 232
    assert metrics["eval_mean_return"] > 8  # an episode lasts at least 8 steps
    rows = [json.loads(line) for line in (tmp_path / "curve.jsonl").read_text().splitlines()]
    assert [row["sim_steps"] for row in rows] == [256, 512, 768, 1000]
    assert all(torch.isfinite(torch.tensor(row["loss_critic"])) for row in rows)
    checkpoint = read_policy_checkpoint(tmp_path / "policy.pt")
    assert checkpoint["sim_steps"] == 1000
    # A crash after the last checkpoint, before its curve row: the rerun reports the
    # checkpoint's counts, not the last row's.
    curve = tmp_path / "curve.jsonl"
    curve.write_text("".join(line + "\n" for line in curve.read_text().splitlines()[:-1]))
    again = train_cartpole(tmp_path, frames=1000, **SMALL)
    assert again["sim_steps"] == 1000 and again["iterations"] == 4


def _run(out: Path, frames: int) -> subprocess.Popen:
    code = (
        "import sys; from pathlib import Path; from baselines.cartpole import train_cartpole\n"
        "if __name__ == '__main__':\n"
        f"    train_cartpole(Path(sys.argv[1]), frames={frames}, **{SMALL!r})\n"
    )
    return subprocess.Popen(
        [sys.executable, "-c", code, str(out)], cwd=ROOT, start_new_session=True,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip


def test_resume_after_a_kill_equals_an_uninterrupted_run(tmp_path):
    frames = 1024
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    assert _run(whole, frames).wait(timeout=300) == 0
    run = _run(killed, frames)
    deadline = time.monotonic() + 300
    while (
        not (killed / "curve.jsonl").exists()
        or len((killed / "curve.jsonl").read_text().splitlines()) < 2
    ):
        assert run.poll() is None and time.monotonic() < deadline, "the run ended before the kill"
        time.sleep(0.2)
    os.killpg(run.pid, signal.SIGKILL)  # the learner and its collector workers
    run.wait()
    assert read_policy_checkpoint(killed / "last.pt")["sim_steps"] < frames
    assert _run(killed, frames).wait(timeout=300) == 0
    a, b = (read_policy_checkpoint(d / "policy.pt") for d in (whole, killed))
    assert a["sim_steps"] == b["sim_steps"] == frames
    for key, value in a["model"].items():
        assert torch.equal(value, b["model"][key]), key
    metrics = json.loads((killed / "metrics.json").read_text())
    assert metrics["resumed_from_iteration"] >= 2


def test_resume_refuses_other_settings_and_names_them(tmp_path):
    train_cartpole(tmp_path, frames=256, **SMALL)
    with pytest.raises(ValueError, match="lr=0.001"):
        train_cartpole(tmp_path, frames=512, **{**SMALL, "lr": 0.01})
    metrics = train_cartpole(tmp_path, frames=512, **{**SMALL, "checkpoint_every": 3})
    assert metrics["sim_steps"] == 512 and metrics["resumed_from_iteration"] == 1
