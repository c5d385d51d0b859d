"""benchmarks/budget_comparison.py --report-only: the table and figure from finished runs."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _script():
    spec = importlib.util.spec_from_file_location(
        "budget_comparison", ROOT / "benchmarks" / "budget_comparison.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _summary(directory: Path, score: float, episodes: int = 4) -> None:
    directory.mkdir(parents=True)
    metrics = {
        m: {"mean": score, "ci68": 0.01} for m in ("prop_fixed_strict", "success", "energy_prop")
    }
    (directory / "summary.json").write_text(json.dumps({"episodes": episodes, "metrics": metrics}))


def test_report_only_writes_the_table_and_names_the_fraction(tmp_path, capsys):
    runs = tmp_path / "runs"
    _summary(runs / "eval_mass", 0.4)
    _summary(runs / "eval_random", 0.0)
    _summary(runs / "x1" / "eval_ppo", 0.1)
    (runs / "x1" / "ppo").mkdir(parents=True)
    (runs / "x1" / "ppo" / "metrics.json").write_text(json.dumps({"sim_steps": 93388}))
    rows = [{"sim_steps": 40000, "val_prop_fixed_strict": 0.05}, {"sim_steps": 93388}]
    (runs / "x1" / "ppo" / "curve.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    out = tmp_path / "report"
    _script().main(
        [
            "--methods",
            "ppo",
            "--episodes",
            "4",
            "--runs",
            str(runs),
            "--out",
            str(out),
            "--report-only",
        ]
    )
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [line["name"] for line in lines[:3]] == [
        "MaSS (learned segmenter + BC search)",
        "ppo",
        "random",
    ]
    assert lines[-1] == {
        "bench": "budget_comparison",
        "name": "mass_passes_ppo_at_fraction",
        "value": 1.0,
        "unit": "at most",
    }
    table = (out / "budget_comparison.md").read_text()
    assert (
        "| ppo | 93,388 | 0.100 ± 0.010 |" in table
        and (out / "budget_comparison.png").stat().st_size
    )


def test_a_partial_evaluation_is_refused(tmp_path):
    runs = tmp_path / "runs"
    _summary(runs / "eval_mass", 0.4, episodes=3)
    with pytest.raises(SystemExit, match="holds 3 episodes, not 4"):
        _script().main(["--methods", "", "--episodes", "4", "--runs", str(runs), "--report-only"])
