"""The imitation target (oracle expert distribution) and the search observation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mass_rl.navigation import LatticePose, Traversability
from mass_rl.search import TopDownCells, oracle_expert_distribution, search_observation
from mass_rl.search.observation import SEARCH_PLANES, from_uint8, to_uint8


def test_expert_puts_its_mass_on_the_objects_and_sums_to_one():
    mug, book = (1.0, 0.0, 0.8), (-2.0, 1.5, 0.4)
    p = oracle_expert_distribution([mug, book])
    assert p.shape == (64, 64) and p.dtype == np.float32
    assert np.isclose(p.sum(), 1.0)
    cells = TopDownCells()
    near = [cells.to_index(cells.lattice.cell_at(x, y)) for x, y, _ in (mug, book)]
    # Each object's cell is a local maximum; within 2 sigma of each lies half of a 2D
    # Gaussian's 1 - exp(-2) (the modes are far apart).
    for i, j in near:
        assert p[i, j] == p[i - 1 : i + 2, j - 1 : j + 2].max()
    distance = np.linalg.norm(cells.points() - np.array(mug[:2]), axis=-1)
    assert np.isclose(p[distance < 1.5].sum(), 0.5 * (1 - np.exp(-2)), atol=0.02)


def test_expert_is_zero_far_from_every_object():
    p = oracle_expert_distribution([(1.0, 0.0, 0.8)])
    distance = np.linalg.norm(TopDownCells().points() - [1.0, 0.0], axis=-1)
    assert p[distance > 5.0].max() < 1e-9
    assert oracle_expert_distribution([]).sum() == 0.0


def test_expert_keeps_to_the_allowed_cells():
    allowed = np.zeros((64, 64), dtype=bool)
    allowed[36:, :] = True  # x >= 1 m only
    p = oracle_expert_distribution([(0.5, 0.0, 0.8)], allowed=allowed)
    assert np.isclose(p.sum(), 1.0) and p[~allowed].sum() == 0.0
    far = np.zeros_like(allowed)
    far[0, 0] = True  # 8 m away: no label rather than noise
    assert oracle_expert_distribution([(0.5, 0.0, 0.8)], allowed=far).sum() == 0.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"sigma": 0.0}, "sigma"), ({"allowed": np.ones((3, 3), bool)}, "allowed")],
)
def test_expert_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        oracle_expert_distribution([(0.0, 0.0, 0.0)], **kwargs)
    with pytest.raises(ValueError, match="points"):
        oracle_expert_distribution([(0.0, float("nan"), 0.0)])


def test_observation_planes_and_exact_uint8_storage():
    trav = Traversability()
    reachable = np.zeros((64, 64), dtype=bool)
    reachable[10:20, 10:20] = True
    top_down = torch.rand(66, 64, 64)
    obs = search_observation(
        top_down,
        traversability=trav,
        pose=LatticePose((2, -1), 1, 1, True),  # facing +y
        reachable=reachable,
        phase=1,
        goals_left=3,
        goals_per_phase=5,
    )
    assert obs.shape == (66 + len(SEARCH_PLANES), 64, 64)
    agent, seen, mask, phase, left = obs[66:]
    assert agent[34, 31] == 1.0 and agent[34, 32] == 0.6 and agent.count_nonzero() == 2
    assert not seen.any() and torch.equal(mask.bool(), torch.from_numpy(reachable))
    assert (phase == 1).all() and torch.allclose(left, torch.tensor(0.6))
    assert (obs[:66] - top_down).abs().max() <= 0.5 / 255 + 1e-7
    assert torch.equal(from_uint8(to_uint8(obs)), obs), "stores exactly in uint8"


def test_observation_refuses_other_cells():
    with pytest.raises(ValueError, match="lattice"):
        search_observation(
            torch.zeros(66, 32, 32),
            traversability=Traversability(),
            pose=LatticePose((0, 0), 0, 1, True),
            reachable=np.ones((64, 64), bool),
            phase=0,
            goals_left=5,
            goals_per_phase=5,
        )
