"""Experiment specs: the shipped configs and the checks of a spec."""

from __future__ import annotations

import pytest

from envs.cli import ConfigError
from mass_rl.experiments import Experiment, Row, experiment_names, load_experiment

SHIPPED = {"leaderboard", "ablation", "threshold", "budget", "failures", "feature_matching"}


def test_the_shipped_experiments_load():
    assert SHIPPED <= set(experiment_names())
    leaderboard = load_experiment("leaderboard")
    assert leaderboard.splits == ("val", "test")
    assert leaderboard.rows[0] == Row(
        "MaSS", ("agent=mass", "perception=learned", "search=learned")
    )
    assert [row.requires is not None for row in leaderboard.rows].count(True) == 3
    # The paper's Table 1 / 2 as fractions.
    assert leaderboard.paper["MaSS"]["val"] == {"prop_fixed_strict": 0.1747, "success": 0.063}
    assert load_experiment("ablation").paper["+ GT both"]["test"]["success"] == 0.3833
    threshold = load_experiment("threshold")
    assert [row.value for row in threshold.rows] == [0.5, 0.6, 0.7, 0.8, 0.9, 0.95]
    assert threshold.metrics == ("num_newly_misplaced", "prop_fixed_strict", "success")
    assert [row.value for row in load_experiment("budget").rows] == [1, 3, 5, 10, 15]
    assert all(m.startswith("failure_") for m in load_experiment("failures").metrics[1:])
    features = load_experiment("feature_matching")
    assert ["+agent.matching=features" in row.overrides for row in features.rows] == [
        False,
        True,
        False,
        True,
    ]


def test_an_unknown_experiment_lists_the_valid_ones():
    with pytest.raises(ConfigError, match=r"unknown experiment 'nope'; valid experiments: abl"):
        load_experiment("nope")


ROWS = [{"label": "a", "overrides": ["agent=random"]}]


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"rows": ROWS, "splits": ["val"], "metric": ["success"]}, r"unknown keys \['metric'\]"),
        ({"rows": [], "splits": ["val"], "metrics": ["success"]}, "no rows"),
        ({"rows": ROWS * 2, "splits": ["val"], "metrics": ["success"]}, "'a' repeat"),
        ({"rows": ROWS, "metrics": ["success"]}, "names no splits"),
        ({"rows": [{"overrides": []}], "splits": ["val"], "metrics": ["x"]}, "row 0 has no label"),
        ({"rows": [{"label": "a", "overrides": "agent=random"}], "splits": ["val"],
          "metrics": ["x"]}, "overrides must be a list"),
        ({"rows": ROWS, "splits": ["val"], "metrics": ["x"], "sweep": "goals"},
         r"a sweep needs a value in every row; \['a'\]"),
        ({"rows": [{"value": 1}], "splits": ["val"], "metrics": ["x"]}, "there is no sweep"),
        ({"rows": ROWS, "splits": ["val"], "metrics": ["x"], "paper": {"b": {}}}, "'b', which is"),
        ({"rows": ROWS, "splits": ["val"], "metrics": ["x"], "paper": {"a": {"test": {}}}},
         "split 'test', not run"),
        ({"rows": ROWS, "splits": ["val"], "metrics": ["x"], "paper": {"a": {"val": {"y": 1}}}},
         r"\['y'\], not in metrics"),
        ({"rows": ROWS, "splits": ["val"], "metrics": ["x"], "paper": {"a": {"val": 0.5}}},
         r"give split -> metric -> value"),
        ({"rows": ROWS, "splits": ["val"], "metrics": ["x"], "paper": {"a": {"val": {"x": "hi"}}}},
         r"not all numbers"),
    ],
)  # fmt: skip
def test_a_bad_spec_is_a_config_error_naming_the_experiment(data, match):
    with pytest.raises(ConfigError, match=r"experiment 'mine': .*" + match):
        Experiment.from_mapping("mine", data)
