"""A tiny experiment through the real evaluate.run: config file, episodes, cache, results."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

from mass_rl.experiments import run_experiment

TINY = """
title: Tiny
splits: [custom]
metrics: [prop_fixed_strict, success, energy_prop]
# Two fresh bathroom tasks, blind random actions on small images, short phases, no workers.
overrides: [agent=random, env.width=32, env.height=32, env.max_steps_walkthrough=4,
            env.max_steps_unshuffle=6, launcher.workers=1, tasks.name=tiny,
            "tasks.scene_seeds=[100]", "tasks.room_types=[bathroom]",
            "tasks.episode_indices=[0,1]"]
rows:
  - {label: seed 0, overrides: []}
  - {label: seed 1, overrides: [seed=1]}
"""


def test_a_tiny_experiment_runs_through_evaluate(tmp_path, where, caplog):
    (tmp_path / "tiny.yaml").write_text(textwrap.dedent(TINY))
    result = run_experiment("tiny", scale="small", config_dir=tmp_path, **where)
    assert [s["episodes"] for s in result.summaries.values()] == [2, 2]
    dirs = sorted(where["cache_dir"].iterdir())
    assert len(dirs) == 2
    for directory in dirs:
        records = [json.loads(line) for line in (directory / "episodes.jsonl").open()]
        assert [r["id"] for r in records] == ["tiny/bathroom/100/0", "tiny/bathroom/100/1"]
        assert json.loads((directory / "config.json").read_text())["tasks"]["name"] == "tiny"
        summary = json.loads((directory / "summary.json").read_text())
        assert summary == result.summaries[f"seed {records[0]['agent']['seed']}", "custom"]
    table = (where["results_dir"] / "tiny" / "tiny.md").read_text()
    assert "| seed 1 | custom | 2 | " in table
    assert Path(where["results_dir"] / "tiny" / "tiny.png").stat().st_size > 1000
    # Again: evaluate.py resumes both directories, nothing runs twice.
    caplog.set_level("INFO", logger="evaluate")
    again = run_experiment("tiny", scale="small", config_dir=tmp_path, **where)
    assert caplog.text.count("resuming: 2 of 2 episodes") == 2
    assert again.summaries == result.summaries
