"""benchmarks/budget_comparison.py --report-only: the table and figure from finished runs."""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path

from envs import split_tasks
from mass_rl.evaluation import EpisodeStore

ROOT = Path(__file__).resolve().parents[2]
VAL = [key.id for key in split_tasks("val")[:4]]


def _script():
    spec = importlib.util.spec_from_file_location(
        "budget_comparison", ROOT / "benchmarks" / "budget_comparison.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _evaluation(directory: Path, score: float, episodes: int = 4) -> None:
    store = EpisodeStore(directory / "episodes.jsonl")
    for episode in VAL[:episodes]:
        store.append({"id": episode, "prop_fixed_strict": score, "success": 0.0,
                      "energy_prop": 1.0 - score})  # fmt: skip


def _report(tmp_path: Path, capsys) -> tuple[list[dict], Path]:
    out = tmp_path / "report"
    _script().main(["--methods", "ppo", "--episodes", "4", "--runs", str(tmp_path / "runs"),
                    "--out", str(out), "--report-only"])  # fmt: skip
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    return lines, out / "budget_comparison"


def test_report_only_writes_the_analysis_table_and_fraction(tmp_path, capsys):
    runs = tmp_path / "runs"
    _evaluation(runs / "eval_mass", 0.4)
    _evaluation(runs / "eval_mass_frontier", 0.05)
    _evaluation(runs / "eval_random", 0.0)
    _evaluation(runs / "x1" / "eval_ppo", 0.1)
    (runs / "x1" / "ppo").mkdir(parents=True)
    (runs / "x1" / "ppo" / "metrics.json").write_text(json.dumps({"sim_steps": 93388}))
    rows = [{"sim_steps": 40000, "val_prop_fixed_strict": 0.05}, {"sim_steps": 93388}]
    (runs / "x1" / "ppo" / "curve.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    lines, out = _report(tmp_path, capsys)
    assert [line["side"] for line in lines] == [
        "MaSS (learned segmenter + BC search)",
        "MaSS w/o semantic search (learned segmenter only)",
        "ppo",
        "random",
    ]
    # The segmenter alone (0.05) does not pass PPO's 0.1; the whole method does, at its budget.
    assert float(lines[2]["mass_passes_at_fraction"]) == 1.0
    with open(out / "budget_comparison.csv") as handle:
        assert [row["side"] for row in csv.DictReader(handle)][2] == "ppo"
    table = (out / "budget_comparison.md").read_text()
    assert "| ppo | 93,388 | 4 | 0.100 ± 0.000 |" in table
    assert (out / "budget_comparison.png").stat().st_size


def test_a_partial_evaluation_is_named_with_its_command(tmp_path, capsys):
    runs = tmp_path / "runs"
    _evaluation(runs / "eval_mass", 0.4, episodes=3)
    _evaluation(runs / "eval_random", 0.0)
    lines, out = _report(tmp_path, capsys)
    assert [line["side"] for line in lines] == ["random"]
    text = (out / "budget_comparison.md").read_text()
    assert "needs 4 val episodes in" in text and "(it has 3)" in text
