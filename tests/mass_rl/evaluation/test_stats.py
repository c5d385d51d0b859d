"""Tests for mass_rl.evaluation.stats: mean and 68% CI (standard error)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mass_rl.evaluation import mean_ci68, summarize


def test_mean_ci68_hand_computed():
    # mean 2.5; deviations -1.5, -0.5, 0.5, 1.5 -> sum of squares 5;
    # sample variance 5/3; standard error sqrt(5/3)/sqrt(4) = sqrt(5/12).
    mean, h = mean_ci68([1.0, 2.0, 3.0, 4.0])
    assert mean == pytest.approx(2.5)
    assert h == pytest.approx(math.sqrt(5 / 12))
    assert h == pytest.approx(0.6454972243679028)


def test_mean_ci68_binary_success():
    # 2 successes of 5: mean 0.4; sample var = (2*0.36 + 3*0.16)/4 = 0.3;
    # SE = sqrt(0.3/5).
    mean, h = mean_ci68([1, 0, 1, 0, 0])
    assert mean == pytest.approx(0.4)
    assert h == pytest.approx(math.sqrt(0.3 / 5))


def test_mean_ci68_matches_numpy_and_uses_ddof1():
    rng = np.random.default_rng(0)
    values = rng.normal(size=37)
    mean, h = mean_ci68(values)
    assert mean == pytest.approx(values.mean())
    assert h == pytest.approx(values.std(ddof=1) / np.sqrt(values.size))
    assert h != pytest.approx(values.std(ddof=0) / np.sqrt(values.size))


def test_mean_ci68_constant_and_single():
    assert mean_ci68([0.7, 0.7, 0.7]) == (pytest.approx(0.7), pytest.approx(0.0, abs=1e-12))
    assert mean_ci68([3.0]) == (3.0, 0.0)
    assert mean_ci68([True, False]) == (0.5, 0.5)


def test_mean_ci68_returns_python_floats():
    mean, h = mean_ci68(np.array([1, 2], dtype=np.int64))
    assert type(mean) is float and type(h) is float


@pytest.mark.parametrize("bad", [[], [1.0, float("nan")], [float("inf")], [[1.0, 2.0]]])
def test_mean_ci68_rejects_bad_input(bad):
    with pytest.raises(ValueError):
        mean_ci68(bad)


def test_summarize_format_and_values():
    records = [
        {"id": "a", "success": 1.0, "prop_fixed": 1.0, "energy_prop": 0.0},
        {"id": "b", "success": 0.0, "prop_fixed": 0.5, "energy_prop": None},
        {"id": "c", "success": 0.0, "prop_fixed": 0.0, "energy_prop": 0.5},
    ]
    summary = summarize(records, ["success", "prop_fixed", "energy_prop", "missing"])
    assert summary["episodes"] == 3
    assert list(summary["metrics"]) == ["success", "prop_fixed", "energy_prop", "missing"]
    for stats in summary["metrics"].values():
        assert set(stats) == {"mean", "ci68"}
    success = summary["metrics"]["success"]
    assert success["mean"] == pytest.approx(1 / 3)
    assert success["ci68"] == pytest.approx(math.sqrt((1 / 3) / 3))  # sample var 1/3
    assert summary["metrics"]["prop_fixed"]["mean"] == pytest.approx(0.5)
    # None (a stored NaN) is left out of that metric only.
    assert summary["metrics"]["energy_prop"] == {
        "mean": pytest.approx(0.25),
        "ci68": pytest.approx(0.25),
    }
    assert summary["metrics"]["missing"] == {"mean": None, "ci68": None}


def test_summarize_empty_and_numpy_values():
    assert summarize([], ["success"]) == {
        "episodes": 0,
        "metrics": {"success": {"mean": None, "ci68": None}},
    }
    summary = summarize([{"x": np.float32(2.0)}, {"x": np.int64(4)}], ["x"])
    assert summary["metrics"]["x"]["mean"] == pytest.approx(3.0)


def test_summarize_rejects_non_numbers():
    with pytest.raises(TypeError, match="success"):
        summarize([{"id": "a", "success": "yes"}], ["success"])
