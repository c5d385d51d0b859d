"""A fake ``evaluate.run`` (evaluate.py's contract, no episodes) and tmp result paths."""

from __future__ import annotations

import collections
import json
from pathlib import Path

import pytest

METRICS = ("prop_fixed_strict", "success", "num_newly_misplaced")


class FakeEvaluate:
    """Writes ``summary.json`` of the first ``episodes``, resuming as evaluate.py does.

    Each metric's mean is ``0.25 * (1 + seed)``, its CI 0.1; ``ran`` counts the
    episodes each output_dir had to run (none twice).
    """

    def __init__(self):
        self.ran = collections.Counter()
        self.configs = []

    def __call__(self, cfg):
        out = Path(cfg.output_dir)
        out.mkdir(parents=True, exist_ok=True)
        done_file = out / "done"
        done = int(done_file.read_text()) if done_file.exists() else 0
        self.ran[out] += max(0, cfg.episodes - done)
        done_file.write_text(str(max(done, cfg.episodes)))
        mean = 0.25 * (1 + cfg.seed)
        summary = {
            "episodes": cfg.episodes,
            "metrics": {m: {"mean": mean, "ci68": 0.1} for m in METRICS},
        }
        (out / "summary.json").write_text(json.dumps(summary))
        self.configs.append(cfg)
        return summary


@pytest.fixture
def fake_evaluate():
    return FakeEvaluate()


@pytest.fixture
def where(tmp_path):
    """run_experiment's cache, results and RESULTS.md, all under tmp_path."""
    return {
        "cache_dir": tmp_path / "cache",
        "results_dir": tmp_path / "results",
        "results_file": tmp_path / "docs" / "RESULTS.md",
    }
