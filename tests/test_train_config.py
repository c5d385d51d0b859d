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
        (["algo=ppo", "algo.encoder=resnet"], "ppo", "algo.encoder must be one of"),
        (["algo=ppo", "algo.frames_per_worker=100"], "ppo", "must divide"),
        (["algo=ppo", "+algo.learning_rate=1"], "ppo", "unknown algo option"),
        (["algo=ppo_search", "env.map=true"], "ppo_search", "does not apply"),
        (["algo=ppo_search", "algo.segmenter=nowhere.pt"], "ppo_search", "no segmenter"),
        (["algo=sb3_ppo", "algo.n_steps=0"], "sb3_ppo", "n_steps"),
    ],
)
def test_bad_settings(overrides, algo, match, tmp_path):
    cfg = _cfg(*overrides, f"output_dir={tmp_path}")
    with pytest.raises(train.ConfigError, match=match):
        train.run(cfg, algo=algo, progress=False)


@pytest.mark.parametrize("env", ["default", "easy"])
@pytest.mark.parametrize(
    "preset",
    [
        "segmentation",
        "bc",
        "bc_smoke",
        "ppo",
        "ppo_smoke",
        "ppo_search",
        "ppo_search_smoke",
        "sb3_ppo",
        "sb3_ppo_smoke",
    ],
)
def test_every_algo_composes_with_every_env_preset(preset, env):
    cfg = _cfg(f"algo={preset}", f"env={env}")
    assert cfg.algo.name in train.ALGORITHMS and cfg.algo.seed == cfg.seed
    assert cfg.env.max_steps_walkthrough > 0 and "map" in cfg.env


def test_ppo_presets_pass_their_option_checks():
    from omegaconf import OmegaConf

    from baselines.ppo import NETWORK_OPTIONS
    from baselines.ppo_core import PPOSettings
    from baselines.ppo_search import SEARCH_OPTIONS

    presets = {"ppo": NETWORK_OPTIONS, "ppo_smoke": NETWORK_OPTIONS}
    presets |= {"ppo_search": SEARCH_OPTIONS, "ppo_search_smoke": SEARCH_OPTIONS}
    for preset, own in presets.items():
        algo = OmegaConf.to_container(_cfg(f"algo={preset}").algo, resolve=True)
        PPOSettings.from_options(algo, ignore=tuple(own))
        assert set(own) <= set(algo), preset


@pytest.mark.parametrize(
    ("script", "own", "other"),
    [("train.py", "algo=ppo", "agent=mass"), ("evaluate.py", "agent=ppo", "algo=")],
)
def test_help_says_what_the_entry_point_does_and_lists_its_own_options(script, own, other):
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    out = subprocess.run(
        [sys.executable, script, "--help"], cwd=root, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0 and out.stdout.startswith(f"{script}: ")
    assert own in out.stdout and other not in out.stdout and "== Config ==" not in out.stdout
