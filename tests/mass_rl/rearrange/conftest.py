"""Builders of hand-made voxel scenes for the map-disagreement tests."""

from __future__ import annotations

import numpy as np
import pytest

from envs import CLASS_INDEX
from mass_rl.mapping import VoxelGrid
from mass_rl.rearrange import Instance, instances_from_voxels

GRID = VoxelGrid()


def _box(lower, upper) -> np.ndarray:
    """Voxel indices of the box ``[lower, upper)``."""
    return np.argwhere(np.ones(np.subtract(upper, lower), dtype=bool)) + np.asarray(lower)


def _instance(name: str, voxels, color=(0.5, 0.5, 0.5)) -> Instance:
    """The one instance of class ``name`` made of ``voxels``, all of colour ``color``."""
    voxels = np.asarray(voxels)
    found = instances_from_voxels(
        voxels, CLASS_INDEX[name], grid=GRID, colors=np.tile(color, (len(voxels), 1))
    )
    assert len(found) == 1, "the voxels form one component"
    return found[0]


@pytest.fixture
def grid() -> VoxelGrid:
    return GRID


@pytest.fixture
def box():
    return _box


@pytest.fixture
def instance():
    return _instance
