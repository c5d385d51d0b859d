"""The viewers' command line: Hydra apps with --help, callable with a list of overrides."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from envs.cli import EXIT_BAD_CONFIG, ConfigError, compose_config, run_app

ROOT = Path(__file__).resolve().parents[2]


def test_compose_names_the_valid_options_of_a_bad_key():
    assert compose_config("show", ["episode=7"]).episode == 7
    with pytest.raises(ConfigError, match="'colour'.*valid options: split, scene, episode"):
        compose_config("show", ["colour=red"])
    assert compose_config("show_map", ["video=true"]).video is True  # show.yaml's options


def test_run_app_exit_codes(capsys):
    seen = []

    def run(cfg):
        if cfg.episode < 0:
            raise ConfigError("episode must be >= 0")
        seen.append(cfg.episode)

    assert run_app("show", run, ["episode=3"]) == 0 and seen == [3]
    assert run_app("show", run, ["episode=-1"]) == EXIT_BAD_CONFIG == 2
    assert run_app("show", run, ["episode"]) == 2
    assert capsys.readouterr().err.splitlines()[0] == "error: episode must be >= 0"


@pytest.mark.parametrize(
    ("module", "options"),
    [
        ("envs.show", ["split=", "scene=", "episode=", "out=", "width=", "video="]),
        ("mass_rl.evaluation.show_map", ["split=", "scene=", "episode=", "out=", "video="]),
        ("mass_rl.evaluation.segmentation", ["checkpoint=", "images=", "threshold=", "out="]),
    ],
)
def test_help_says_what_the_module_does_and_lists_its_options(module, options, tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", module, "--help"],
        cwd=tmp_path,  # Hydra writes nothing for --help, and the configs are found from anywhere
        capture_output=True,
        text=True,
        check=True,
    )
    assert result.stdout.startswith(f"python -m {module}: ")
    assert "Options:" in result.stdout
    for option in options:
        assert f"  {option}" in result.stdout
    assert list(tmp_path.iterdir()) == []


def test_compose_config_inside_a_hydra_run():
    """As ``evaluate.py experiment=NAME`` does: Hydra is already set up on configs/."""
    from hydra import initialize_config_dir

    from envs.cli import CONFIGS

    with initialize_config_dir(version_base="1.3", config_dir=str(CONFIGS)):
        assert compose_config("config", ["agent=random"]).agent.name == "random"
        with pytest.raises(ConfigError, match="valid options"):
            compose_config("config", ["nonexistent_key=1"])
