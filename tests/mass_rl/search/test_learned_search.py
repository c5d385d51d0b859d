"""The learned search: network, checkpoints, and goals drawn only among reachable cells."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mass_rl.mapping import SemanticVoxelMap
from mass_rl.navigation import LatticePose, Traversability
from mass_rl.perception.learned import CheckpointError
from mass_rl.search import (
    LearnedSearchPolicy,
    SemanticSearchPolicy,
    load_search_checkpoint,
    make_search_policy,
    masked_log_probs,
    save_search_checkpoint,
)
from mass_rl.search.external import ExternalSearchPolicy

SHIPPED = "checkpoints/search.pt"


def test_network_shape_and_masked_softmax():
    torch.manual_seed(0)
    net = SemanticSearchPolicy(hidden=16, dilations=(1, 2))
    logits = net(torch.rand(3, net.in_channels, 64, 64))
    mask = torch.zeros(3, 64, 64, dtype=torch.bool)
    mask[:, 5, 7] = True
    mask[0, 9, 9] = True
    probs = masked_log_probs(logits, mask).exp()
    assert probs.shape == (3, 64, 64)
    assert torch.allclose(probs.flatten(1).sum(1), torch.ones(3))
    assert probs[~mask].eq(0).all() and probs[1, 5, 7] == 1.0
    with pytest.raises(ValueError, match="channels"):
        net(torch.rand(1, 3, 64, 64))


def test_checkpoint_round_trip(tmp_path):
    torch.manual_seed(0)
    net = SemanticSearchPolicy(hidden=16, dilations=(1, 2, 4))
    save_search_checkpoint(tmp_path / "s.pt", net, metrics={"sim_steps": 7})
    loaded, extra = load_search_checkpoint(tmp_path / "s.pt")
    x = torch.rand(1, net.in_channels, 64, 64)
    assert torch.equal(loaded(x), net.eval()(x)) and extra["metrics"]["sim_steps"] == 7


def test_wrong_files_get_clear_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no search checkpoint"):
        load_search_checkpoint(tmp_path / "missing.pt")
    (tmp_path / "empty.pt").write_bytes(b"")
    (tmp_path / "noise.pt").write_bytes(np.random.default_rng(0).bytes(256))
    for name in ("empty.pt", "noise.pt"):
        with pytest.raises(CheckpointError, match="not a readable checkpoint: ."):
            load_search_checkpoint(tmp_path / name)
    with pytest.raises(CheckpointError, match="not a mass-rl-search-v1 checkpoint"):
        load_search_checkpoint("checkpoints/segmenter.pt")
    net = SemanticSearchPolicy(hidden=16)
    save_search_checkpoint(tmp_path / "bad.pt", net)
    data = torch.load(tmp_path / "bad.pt", weights_only=True)
    data["hidden"] = 32  # weights that do not fit the stored architecture
    torch.save(data, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError, match="no valid search policy"):
        load_search_checkpoint(tmp_path / "bad.pt")


def test_the_shipped_checkpoint_loads_with_weights_only():
    net, extra = load_search_checkpoint(SHIPPED)
    assert isinstance(net, SemanticSearchPolicy) and not net.training
    assert extra["metrics"]["sim_steps"] > 0 and extra["metrics"]["maps"] > 0


def _walled_traversability() -> Traversability:
    trav = Traversability()
    obstacles = torch.zeros(320, 320, dtype=torch.bool)
    obstacles[150:170, 175] = True  # a wall at y = 0.75 m: the far side is still reachable
    trav.update(obstacles)
    return trav


def test_learned_goals_are_reachable_seeded_and_counted():
    torch.manual_seed(0)
    net = SemanticSearchPolicy(hidden=16)
    trav, vmap = _walled_traversability(), SemanticVoxelMap()
    pose = LatticePose((0, 0), 0, 1, True)

    def goals(policy, seed):
        policy.reset(seed=seed)
        return [
            policy.next_goals(vmap=vmap, traversability=trav, pose=pose, phase=0) for _ in range(3)
        ]

    policy = LearnedSearchPolicy(net=net, goals_per_phase=2)
    first = goals(policy, 4)
    assert first[2] == [] and policy.budget.remaining(0) == 0
    assert all(trav.is_free(g[0]) and g[0] != (0, 0) for g in first[:2])
    assert goals(policy, 4) == first, "same seed, same goals"
    greedy = LearnedSearchPolicy(net=net, argmax=True)
    assert goals(greedy, 0)[:2] == goals(greedy, 1)[:2], "argmax does not depend on the seed"
    with pytest.raises(ValueError, match="exactly one"):
        LearnedSearchPolicy()
    with pytest.raises(ValueError, match="temperature"):
        LearnedSearchPolicy(net=net, temperature=0.0)
    assert isinstance(make_search_policy("learned", checkpoint=SHIPPED), LearnedSearchPolicy)


def test_external_policy_snaps_an_unreachable_cell_to_the_nearest_reachable():
    trav = Traversability()
    obstacles = torch.zeros(320, 320, dtype=torch.bool)
    obstacles[195:206, 155:166] = True  # blocks lattice cell (8, 0), top-down (40, 32)
    trav.update(obstacles)
    policy = ExternalSearchPolicy()
    policy.reset(seed=0)
    policy.set_goal((40, 32))
    (goal,) = policy.next_goals(
        vmap=None, traversability=trav, pose=LatticePose((0, 0), 0, 1, True), phase=0
    )
    assert not trav.is_free((8, 0)) and trav.is_free(goal)
    assert abs(goal[0] - 8) + abs(goal[1]) <= 2
    with pytest.raises(RuntimeError, match="set_goal"):
        policy.next_goals(
            vmap=None, traversability=trav, pose=LatticePose((0, 0), 0, 1, True), phase=0
        )
    with pytest.raises(ValueError, match="off the top-down map"):
        policy.set_goal((64, 0))
