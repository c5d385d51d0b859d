"""The segmentation evaluation command, and the shipped checkpoint."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from envs import CLASSES
from envs.cli import ConfigError, compose_config
from mass_rl.evaluation import segmentation
from mass_rl.perception import LearnedSegmenter
from mass_rl.perception.learned import save_checkpoint
from mass_rl.perception.model import SegmentationNet

SHIPPED = Path(__file__).resolve().parents[3] / "checkpoints" / "segmenter.pt"


def test_the_command_prints_json_lines_and_draws_the_picture(tmp_path, capsys):
    save_checkpoint(tmp_path / "s.pt", SegmentationNet(widths=(4, 4, 4, 4), head_width=4))
    args = [f"checkpoint={tmp_path / 's.pt'}", "images=3", "width=32", "height=32", "show=2"]
    assert segmentation.main([*args, f"out={tmp_path / 'out'}"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    names = [line["name"] for line in lines]
    assert names[:3] == ["miou_all", "miou_pickupable", "pixel_accuracy"]
    assert names.count("iou") == len(CLASSES) and names.count("threshold_sweep") == 6
    assert (tmp_path / "out" / "segmentation.png").stat().st_size > 1000
    assert len((tmp_path / "out" / "metrics.jsonl").read_text().splitlines()) == len(lines)


def test_bad_arguments_exit_2(tmp_path, capsys):
    assert segmentation.main(["images=0"]) == 2
    assert segmentation.main(["colour=red"]) == 2
    assert segmentation.main([f"checkpoint={tmp_path / 'missing.pt'}"]) == 2
    assert capsys.readouterr().err.count("error: ") == 3
    for bad, match in [
        ("threshold=2", "threshold"),
        ("images=many", "images must be an integer"),
        ("split=dev", "split"),
        ("object_view_share=-1", "object_view_share"),
    ]:
        with pytest.raises(ConfigError, match=match):
            segmentation.check_options(compose_config("segmentation_eval", [bad]))
    assert segmentation.check_options(compose_config("segmentation_eval", ["threshold=1"]))[
        "threshold"
    ] == pytest.approx(1.0)


def test_the_shipped_checkpoint_loads_for_this_class_table():
    segmenter = LearnedSegmenter(checkpoint=SHIPPED)
    assert SHIPPED.stat().st_size <= 10 * 2**20
    assert segmenter.info["metrics"]["miou_all"] > 0.3  # what its model card reports
