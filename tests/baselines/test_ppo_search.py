"""algo=ppo_search: PPO over navigation goals, budget shares, search.pt for search=learned."""

from __future__ import annotations

import json
from pathlib import Path

from hydra import compose, initialize_config_dir

import train
from mass_rl.search.network import load_search_checkpoint

CONFIGS = str(Path(__file__).resolve().parents[2] / "configs")
BUDGET = 120


def test_smoke_run_stops_exactly_at_the_budget_and_exports_the_search(tmp_path):
    with initialize_config_dir(version_base="1.3", config_dir=CONFIGS):
        cfg = compose(
            "train",
            overrides=[
                "algo=ppo_search_smoke",
                "env=easy",
                "algo.val_episodes=1",
                f"budget.sim_steps={BUDGET}",
                f"output_dir={tmp_path}",
            ],
        )
    metrics = train.run(cfg, algo="ppo_search", progress=False)
    assert metrics["sim_steps"] == BUDGET  # the worker's share ended its last episode
    rows = [json.loads(line) for line in (tmp_path / "curve.jsonl").read_text().splitlines()]
    assert rows[-1]["sim_steps"] == BUDGET and all(r["sim_steps"] <= BUDGET for r in rows)
    assert "val_prop_fixed_strict" in rows[-1]
    net, extra = load_search_checkpoint(tmp_path / "search.pt")
    assert net.hidden == 8 and extra["sim_steps"] == BUDGET
