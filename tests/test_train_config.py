"""train.py: the Hydra config composes, bad settings fail clearly."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

import train

CONFIGS = str(Path(__file__).resolve().parents[1] / "configs")


def _cfg(*overrides: str):
    with initialize_config_dir(version_base="1.3", config_dir=CONFIGS):
        return compose("train", overrides=["algo=segmentation", *overrides])


def test_default_config():
    cfg = _cfg()
    assert cfg.algo.name == "segmentation" and cfg.algo.seed == cfg.seed
    assert cfg.budget.sim_steps > cfg.algo.train_images.images + cfg.algo.val_images.images


@pytest.mark.parametrize(
    ("overrides", "algo", "match"),
    [
        ([], "dreamer", "unknown algo"),
        (["budget.sim_steps=0"], "segmentation", "sim_steps"),
        (["logger.backend=wandb"], "segmentation", "logger.backend"),
    ],
)
def test_bad_settings(overrides, algo, match, tmp_path):
    cfg = _cfg(*overrides, f"output_dir={tmp_path}")
    with pytest.raises(train.ConfigError, match=match):
        train.run(cfg, algo=algo, progress=False)
