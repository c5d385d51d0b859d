"""Comparison tables and sweep plots from evaluate.py output directories."""

from __future__ import annotations

import json

import pytest

from mass_rl.evaluation.compare import main


def _summary(directory, value, episodes=4):
    directory.mkdir()
    metrics = {
        "success": {"mean": value, "ci68": 0.1},
        "prop_fixed_strict": {"mean": value, "ci68": 0.05},
    }
    (directory / "summary.json").write_text(json.dumps({"episodes": episodes, "metrics": metrics}))


def test_table_csv_and_sweep_plot(tmp_path, capsys):
    _summary(tmp_path / "g1", 0.25)
    _summary(tmp_path / "g3", 0.5)
    out = tmp_path / "res" / "budget"
    main(
        [
            str(tmp_path / "g1"),
            str(tmp_path / "g3"),
            "--out",
            str(out),
            "--metrics",
            "success",
            "prop_fixed_strict",
            "--sweep",
            "goals",
            "--values",
            "1",
            "3",
        ]
    )
    table = out.with_suffix(".md").read_text().splitlines()
    assert table[2] == "| g1 | 4 | 0.250 ± 0.100 | 0.250 ± 0.050 |"
    assert out.with_suffix(".csv").read_text().splitlines()[2].startswith("g3,4,0.5,0.1,0.5,0.05")
    assert out.with_suffix(".png").stat().st_size > 0
    assert "| g3 | 4 | 0.500 ± 0.100" in capsys.readouterr().out


def test_missing_summary_and_bad_sweep(tmp_path):
    with pytest.raises(FileNotFoundError, match="summary.json"):
        main([str(tmp_path), "--out", str(tmp_path / "x")])
    _summary(tmp_path / "a", 0.1)
    with pytest.raises(SystemExit):
        main([str(tmp_path / "a"), "--out", str(tmp_path / "x"), "--sweep", "goals"])
