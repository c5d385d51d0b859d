"""run_experiment with a fake evaluate.run: cache, tables, plots, RESULTS.md, skips, errors."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from envs.cli import ConfigError
from mass_rl.experiments import Experiment, Row, run_experiment

MASS = ("perception=learned", "search=learned")
ROOT = Path(__file__).resolve().parents[3]


def _run(name, fake, where, **options):
    return run_experiment(name, evaluate_fn=fake, **{"scale": "small", **where, **options})


def test_experiments_sharing_a_configuration_run_its_episodes_once(fake_evaluate, where):
    ablation = _run("ablation", fake_evaluate, where)
    failures = _run("failures", fake_evaluate, where)
    mass = [c for c in fake_evaluate.configs if c.agent.perception.name == "learned"
            and c.agent.search.name == "learned"]  # fmt: skip
    # MaSS on val and test, asked for by both experiments: one directory each, run once.
    assert len({c.output_dir for c in mass}) == 2 and len(mass) == 4
    assert all(fake_evaluate.ran[d] == 20 for d in fake_evaluate.ran)
    assert len(fake_evaluate.ran) == 10  # 4 ablation rows + frontier search, 2 splits
    shared = ablation.summaries["MaSS", "val"]
    assert failures.summaries["MaSS", "val"] == shared and shared["episodes"] == 20
    # Every row runs the same episodes: the first 20 of the split.
    assert {(c.split, c.episodes) for c in fake_evaluate.configs} == {("val", 20), ("test", 20)}
    named = json.loads((Path(mass[0].output_dir) / "config.json").read_text())
    assert named["overrides"] == ["agent=mass", *MASS, "split=val"]
    assert named["agent"]["perception"]["name"] == "learned" and named["split"] == "val"
    assert set(named["files"]) == {"checkpoints/segmenter.pt", "checkpoints/search.pt"}


def test_another_override_or_a_larger_scale(fake_evaluate, where):
    first = _run("ablation", fake_evaluate, where, splits=["val"])
    dirs = {c.output_dir for c in fake_evaluate.configs}
    _run("ablation", fake_evaluate, where, splits=["val"], overrides=["seed=1"])
    assert len({c.output_dir for c in fake_evaluate.configs} - dirs) == 4
    # A larger scale extends the same directories.
    medium = _run("ablation", fake_evaluate, where, splits=["val"], scale="medium")
    assert medium.summaries["MaSS", "val"]["episodes"] == 200
    assert {c.output_dir for c in fake_evaluate.configs[-4:]} == dirs
    assert all(fake_evaluate.ran[Path(d)] == 200 for d in dirs)
    assert set(first.summaries) == {(label, "val") for label in first.experiment.labels}


def test_a_scale_may_be_a_number_of_episodes(fake_evaluate, where):
    result = _run("ablation", fake_evaluate, where, splits=["val"], scale="7")
    assert {s["episodes"] for s in result.summaries.values()} == {7}


def test_a_scale_never_asks_more_than_the_split_has(fake_evaluate, where):
    # env=easy keeps 25 val tasks: medium (200) and full both run those 25.
    for scale in ("medium", "full"):
        result = _run("ablation", fake_evaluate, where, splits=["val"], scale=scale,
                      overrides=["env=easy"])  # fmt: skip
        assert {s["episodes"] for s in result.summaries.values()} == {25}


PAPER = Experiment(
    "mine",
    [Row("one", ["agent=random"]), Row("two", ["agent=random", "seed=1"])],
    ["val", "test"],
    ["success", "prop_fixed_strict"],
    title="Mine",
    description="Two random rows.",
    paper={"two": {"val": {"success": 0.063}}},
)


def test_table_csv_and_bar_plot(fake_evaluate, where):
    result = _run(PAPER, fake_evaluate, where)
    out = where["results_dir"] / "mine"
    table = (out / "mine.md").read_text()
    assert table.startswith("## Mine\n\nTwo random rows.\n\n`python evaluate.py experiment=mine "
                            "scale=small`: the first 20 episodes")  # fmt: skip
    assert (
        "| configuration | split | episodes | success | prop_fixed_strict | paper success |\n"
        "|---|---|---|---|---|---|\n"
        "| one | val | 20 | 0.250 ± 0.100 | 0.250 ± 0.100 |  |\n"
        "| two | val | 20 | 0.500 ± 0.100 | 0.500 ± 0.100 | 0.0630 |\n"
        "| one | test | 20 | 0.250 ± 0.100 | 0.250 ± 0.100 |  |\n"
    ) in table
    assert table.endswith("![mine](mine.png)\n")
    with open(out / "mine.csv") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["configuration", "split", "episodes", "success", "success_ci68",
                       "prop_fixed_strict", "prop_fixed_strict_ci68", "paper_success"]  # fmt: skip
    assert rows[2] == ["two", "val", "20", "0.5", "0.1", "0.5", "0.1", "0.063"]
    assert len(rows) == 5 and rows[4][:2] == ["two", "test"]
    assert (out / "mine.png").stat().st_size > 1000
    assert set(result.files) >= {out / "mine.md", out / "mine.csv", where["results_file"]}


def test_results_md_section_is_replaced_and_the_rest_kept(fake_evaluate, where):
    results = where["results_file"]
    results.parent.mkdir(parents=True)
    results.write_text("# Results\n\nMy notes.\n\n<!-- experiment:other -->\nkeep me\n"
                       "<!-- /experiment:other -->\n")  # fmt: skip
    _run(PAPER, fake_evaluate, where, splits=["val"])
    _run(PAPER, fake_evaluate, where, overrides=["seed=2"])
    text = results.read_text()
    assert text.count("<!-- experiment:mine -->") == 1 and text.count("## Mine") == 1
    assert "seed=2" in text and "| one | test |" in text  # the second run's section
    assert text.startswith("# Results\n\nMy notes.\n\n<!-- experiment:other -->\nkeep me\n")
    assert "![mine](../results/mine/mine.png)" in text


def test_a_fresh_results_md_is_created(fake_evaluate, where):
    _run(PAPER, fake_evaluate, where, splits=["val"])
    text = where["results_file"].read_text()
    assert text.startswith("# Results\n") and text.rstrip().endswith("<!-- /experiment:mine -->")


def test_a_sweep_plots_each_metric_against_its_values(fake_evaluate, where):
    sweep = Experiment(
        "goals",
        [Row(f"{g}", [f"search.goals_per_phase={g}"], value=g) for g in (3, 1)],
        ["val"],
        ["num_newly_misplaced", "success"],
        overrides=["agent=mass", *MASS],
        sweep="navigation goals per phase",
    )
    result = _run(sweep, fake_evaluate, where)
    assert list(result.summaries) == [("3", "val"), ("1", "val")]
    assert (where["results_dir"] / "goals" / "goals.png").stat().st_size > 1000
    assert [c.agent.search.goals_per_phase for c in fake_evaluate.configs] == [3, 1]


def test_optional_rows_are_skipped_while_their_file_is_missing(
    fake_evaluate, where, tmp_path, caplog
):
    caplog.set_level("INFO", logger="mass_rl.experiments.run")
    checkpoint = tmp_path / "policy.pt"
    spec = Experiment(
        "opt",
        [Row("random", ["agent=random"]), Row("ppo", ["agent=random", "seed=1"],
                                              requires=str(checkpoint))],
        ["val"],
        ["success"],
    )  # fmt: skip
    result = _run(spec, fake_evaluate, where)
    assert list(result.summaries) == [("random", "val")] and result.skipped == (spec.rows[1],)
    assert f"skipping row 'ppo': {checkpoint} is missing" in caplog.text
    assert f"Not run: ppo (needs `{checkpoint}`)." in (where["results_file"]).read_text()
    checkpoint.write_bytes(b"trained")
    assert list(_run(spec, fake_evaluate, where).summaries) == [("random", "val"), ("ppo", "val")]
    assert "Not run" not in where["results_file"].read_text()


def test_a_progress_line_per_configuration(fake_evaluate, where, caplog):
    caplog.set_level("INFO", logger="mass_rl.experiments.run")
    _run(PAPER, fake_evaluate, where, splits=["val"])
    assert "mine [1/2] one, val: 20 episodes -> " in caplog.text
    assert "mine [2/2] two, val: 20 episodes, success 0.500 ± 0.100" in caplog.text


@pytest.mark.parametrize(
    ("experiment", "options", "match"),
    [
        ("nope", {}, r"unknown experiment 'nope'; valid experiments: ablation, breakdown, "),
        ("ablation", {"scale": "huge"}, r"unknown scale 'huge'; valid scales: small, medium, "),
        ("ablation", {"scale": "0"}, r"unknown scale '0'; .* or a positive number of episodes"),
        ("ablation", {"splits": ["train"]}, r"split 'train' is not one of its splits"),
        (Experiment("bad", [Row("typo", ["search=learnd"])], ["val"], ["success"]), {},
         r"experiment 'bad': row 'typo' does not compose: .*search/learnd"),
        (Experiment("bad", [Row("typo", ["agent=random", "env.widht=3"])], ["val"], ["x"]), {},
         r"row 'typo' does not compose: Could not override 'env.widht'"),
        (Experiment("bad", [Row("r", ["agent=random", "env.width=0"])], ["val"], ["x"]), {},
         r"row 'r', val: env.width must be >= 1"),
        (Experiment("bad", [Row("r", ["agent=random"], requires="/no/file")], ["val"], ["x"]), {},
         r"no row to run"),
        (Experiment("bad", [Row("r", ["agent=random"])], ["dev"], ["x"]), {},
         r"split 'dev' is not a split; valid: train, val, test, tune, custom"),
        (Experiment("bad", [Row("r", ["agent=random"])], ["custom"], ["x"]), {},
         r"row 'r', custom: split=custom runs the tasks of tasks.scene_seeds"),
    ],
)  # fmt: skip
def test_bad_names_scales_and_rows_are_config_errors_before_anything_runs(
    experiment, options, match, fake_evaluate, where
):
    with pytest.raises(ConfigError, match=match):
        _run(experiment, fake_evaluate, where, **options)
    assert not fake_evaluate.configs and not where["results_dir"].exists()


def test_evaluate_py_runs_an_experiment_with_the_other_overrides_on_every_row():
    from evaluate import experiment_overrides

    given = ["experiment=budget", "scale=small", "launcher.workers=2", "+experiment=x", "seed=3"]
    assert experiment_overrides(given) == ["launcher.workers=2", "seed=3"]


def test_evaluate_py_reports_a_bad_experiment_and_lists_them_in_its_help():
    import subprocess
    import sys

    run = subprocess.run(
        [sys.executable, "evaluate.py", "experiment=nope", "scale=small"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    # An unknown group option: Hydra lists the valid ones (status 1, as for any group).
    assert run.returncode == 1 and "leaderboard" in run.stderr and "nope" in run.stderr
    helped = subprocess.run(
        [sys.executable, "evaluate.py", "--help"], cwd=ROOT, capture_output=True, text=True
    )
    assert "experiment=NAME scale=small|medium|full" in helped.stdout
