"""experiment=sample_efficiency (issue 19): the budget comparison's runs, reused, never rerun."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from envs import split_tasks
from mass_rl.evaluation import EpisodeStore
from mass_rl.experiments import Experiment, run_experiment
from mass_rl.experiments.sample_efficiency import budget_comparison

VAL = [key.id for key in split_tasks("val")[:20]]
METRICS = ["prop_fixed_strict", "success"]


@pytest.mark.parametrize(
    ("curve", "target", "budget", "fraction"),
    [
        ([(93388, 0.44)], 0.33, 93388, 1.0),  # MaSS: one point, its whole budget
        ([(93388, 0.44)], 0.33, 10 * 93388, 0.1),  # PPO with 10x the budget
        ([(40, 0.6), (10, 0.1), (20, 0.5)], 0.3, 80, 0.25),  # the first point above, in order
        ([(10, 0.3)], 0.3, 80, None),  # equal is not passing
        ([(10, 0.1), (20, 0.2)], 0.3, 80, None),
        ([], 0.0, 80, None),
    ],
)
def test_the_crossing_fraction(curve, target, budget, fraction):
    assert budget_comparison().crossing_fraction(curve, target, budget) == fraction


def test_the_crossing_needs_a_budget():
    with pytest.raises(ValueError, match="budget"):
        budget_comparison().crossing_fraction([(1, 1.0)], 0.0, 0)


def _evaluation(directory: Path, score: float, episodes: int = 20) -> None:
    store = EpisodeStore(directory / "episodes.jsonl")
    for k, episode in enumerate(VAL[:episodes]):
        store.append({"id": episode, "prop_fixed_strict": score + 0.1 * (k % 2), "success": 0.0})


def _runs(tmp_path: Path) -> Path:
    runs = tmp_path / "comparison"
    _evaluation(runs / "mass", 0.4)
    _evaluation(runs / "mass_frontier", 0.02)  # the segmenter alone: mean 0.07 > PPO's 0.05
    _evaluation(runs / "eval_random", 0.0)
    _evaluation(runs / "x1" / "eval_ppo", 0.0)
    _evaluation(runs / "x1" / "eval_ppo_search", 0.5, episodes=12)  # too few: named
    for method, steps in (("ppo", 93388), ("ppo_search", 93000)):
        (runs / "x1" / method).mkdir(parents=True)
        (runs / "x1" / method / "metrics.json").write_text(json.dumps({"sim_steps": steps}))
    _evaluation(runs / "bc_m1500" / "eval_val", 0.3)  # BC on the dataset's first maps
    (runs / "bc_m1500" / "metrics.json").write_text(json.dumps({"sim_steps_total": 31996}))
    curve = [{"sim_steps": 40000, "val_prop_fixed_strict": 0.02}, {"sim_steps": 93388}]
    (runs / "x1" / "ppo" / "curve.jsonl").write_text("".join(json.dumps(r) + "\n" for r in curve))
    return runs


def test_the_comparison_as_an_experiment(tmp_path, where):
    runs = _runs(tmp_path)
    experiment = Experiment(
        "sample_efficiency",
        [],
        ["val"],
        METRICS,
        title="Sample efficiency",
        analysis="sample_efficiency",
        options={
            "runs": str(runs),
            "mass_eval": str(runs / "mass"),
            "segmenter_eval": str(runs / "mass_frontier"),
            "bc_prefixes": {3000: str(runs / "bc_m3000"), 1500: str(runs / "bc_m1500")},
        },
    )
    evaluated = []
    result = run_experiment(experiment, scale="small", evaluate_fn=evaluated.append, **where)
    assert evaluated == [] and result.summaries == {}  # nothing trained or evaluated
    out = where["results_dir"] / "sample_efficiency"
    assert sorted(p.name for p in out.iterdir()) == [
        "sample_efficiency.csv",
        "sample_efficiency.md",
        "sample_efficiency.png",
    ]
    with open(out / "sample_efficiency.csv") as handle:
        rows = {row["side"]: row for row in csv.DictReader(handle)}
    assert list(rows) == [
        "MaSS (learned segmenter + BC search)",
        "MaSS w/o semantic search (learned segmenter only)",
        "MaSS, BC on its first 1,500 maps",
        "ppo",
        "random",
    ]
    assert rows["MaSS, BC on its first 1,500 maps"]["sim_steps"] == "31996"
    # The MaSS side's first point above PPO's final score: the segmenter's 10,500 steps.
    assert rows["ppo"]["mass_passes_at_fraction"] == str(10500 / 93388)
    assert float(rows["MaSS (learned segmenter + BC search)"]["prop_fixed_strict"]) == (
        pytest.approx(0.45)
    )
    text = (out / "sample_efficiency.md").read_text()
    assert "| ppo | 93,388 | 20 | 0.050 ± " in text and "≤ 0.11 of 93,388 steps" in text
    # What is missing is named with the command that makes it.
    assert "ppo_map: needs its training run" in text
    assert (
        "python benchmarks/budget_comparison.py --multiple 1 --episodes 20 --methods ppo_map"
        in text
    )
    assert "ppo_search: needs 20 val episodes in" in text and "(it has 12)" in text
    assert "MaSS, BC on its first 3,000 maps: needs its training run" in text
    assert "python train.py algo=bc algo.maps=3000 algo.val_episodes=0 output_dir=" in text
    assert (
        "python evaluate.py agent=mass perception=learned search=learned search.checkpoint=" in text
    )
    assert "![sample_efficiency](sample_efficiency.png)" in text
    assert "<!-- experiment:sample_efficiency -->" in where["results_file"].read_text()


def test_nothing_to_report_is_an_error(tmp_path, where):
    experiment = Experiment("se", [], ["val"], METRICS, analysis="sample_efficiency",
                            options={"runs": str(tmp_path / "none")})  # fmt: skip
    with pytest.raises(Exception, match="nothing of the comparison to report.*budget_comparison"):
        run_experiment(experiment, scale="small", **where)


def test_the_shipped_config_loads():
    from mass_rl.experiments import load_experiment

    experiment = load_experiment("sample_efficiency")
    assert experiment.rows == () and experiment.analysis == "sample_efficiency"
    assert load_experiment("breakdown").analysis == "breakdown"


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"analysis": "breakdwon"}, "unknown analysis 'breakdwon'; valid analyses: breakdown"),
        ({"options": {"bins": 3}}, "options but no analysis"),
        ({"analysis": "breakdown", "options": [1]}, "options must be a mapping"),
        ({}, "it has no rows"),
    ],
)
def test_an_analysis_is_checked(options, message):
    from envs.cli import ConfigError

    with pytest.raises(ConfigError, match=message):
        Experiment("mine", [], ["val"], ["success"], **options)
