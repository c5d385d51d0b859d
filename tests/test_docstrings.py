"""Every docstring ``Examples:`` block of the package runs and prints what it shows."""

from __future__ import annotations

import doctest
import importlib
import pkgutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("envs", "mass_rl", "baselines")
SCRIPTS = ("evaluate", "train")


def _modules() -> list[str]:
    names = list(SCRIPTS)
    for package in PACKAGES:
        path = [str(ROOT / package)]
        names.append(package)
        names += [m.name for m in pkgutil.walk_packages(path, prefix=f"{package}.")]
    return sorted(names)


MODULES = _modules()


def test_every_package_is_found():
    assert {"mass_rl.mapping.voxel_map", "envs.sim.camera", "evaluate"} <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS, verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {name} failed"
