"""envs.sim.actions.action_index: names and integer scalars of any kind; nothing else."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from envs import ACTIONS
from envs.sim.actions import action_index


@pytest.mark.parametrize("action", [3, np.int64(3), np.array(3), torch.tensor(3), ACTIONS[3]])
def test_integer_scalars_and_names(action):
    assert action_index(action) == 3


@pytest.mark.parametrize("action", [1.5, 1.0, True, float("inf"), np.array([1, 2]), None, "1"])
def test_anything_else_is_refused_with_what_is_valid(action):
    with pytest.raises(ValueError, match="valid"):
        action_index(action)


def test_out_of_range_names_the_range():
    with pytest.raises(ValueError, match=f"valid: 0..{len(ACTIONS) - 1}"):
        action_index(len(ACTIONS))
