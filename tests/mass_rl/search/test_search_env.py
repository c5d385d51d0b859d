"""SemanticSearchEnv: specs alone and batched, phase logic, and the same episode as MassAgent."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import torch
from torchrl.envs import SerialEnv
from torchrl.envs.utils import check_env_specs

from envs import FewCoreParallelEnv, RearrangeSim, split_tasks
from mass_rl.agent import MassAgent
from mass_rl.budget import BudgetExceededError, SimStepBudget
from mass_rl.evaluation.runner import run_episode
from mass_rl.perception import GroundTruthSegmenter
from mass_rl.search import LearnedSearchPolicy, SemanticSearchPolicy, masked_log_probs
from mass_rl.search.env import SemanticSearchEnv, masked_search_env

SMALL = dict(width=48, height=48, goals_per_phase=2, explore_steps=(40, 40))


def _val_task(n: int = 0):
    return split_tasks("val")[n]


def test_specs_alone():
    env = masked_search_env(split="val", **SMALL)
    try:
        check_env_specs(env, seed=0)
    finally:
        env.close()


@pytest.mark.parametrize("batched", [SerialEnv, FewCoreParallelEnv])
def test_specs_batched(batched):
    env = batched(2, functools.partial(masked_search_env, split="val", **SMALL))
    try:
        check_env_specs(env, seed=0)
    finally:
        env.close()


def test_phases_goals_and_the_last_step():
    env = masked_search_env(split="val", **SMALL)
    try:
        td = env.rollout(10, break_when_any_done=True)
    finally:
        env.close()
    phases = td["phase"].flatten().tolist()
    goals_left = td["goals_left"].flatten().tolist()
    assert phases == [0, 0, 1, 1], "two goals a phase, then the episode ends"
    assert goals_left == [2, 1, 2, 1]
    done = td["next", "done"].flatten()
    assert done.tolist() == [False, False, False, True]
    steps = td["next", "low_level_steps"].flatten()
    assert (steps > 0).all()
    assert td["next", "info", "num_initially_misplaced"][-1].item() >= 1, "RoomR metrics at the end"
    assert td["next", "info", "num_initially_misplaced"][:-1].eq(0).all(), "zeros before"
    # The mask is the observation's reachable plane, and the random actions kept to it.
    mask = td["action_mask"]
    reachable = td["observation"][:, -3].flatten(1).bool()
    assert torch.equal(mask, reachable)
    assert mask.gather(1, td["action"][:, None]).all()


def test_budget_charges_every_low_level_step():
    budget = SimStepBudget(10_000)
    env = masked_search_env(split="val", budget=budget, **SMALL)
    try:
        td = env.rollout(10)
        assert budget.used == int(td["next", "low_level_steps"].sum())
        env.base_env.budget = SimStepBudget(3)
        env.reset()
        with pytest.raises(BudgetExceededError):
            env.rand_step(env.reset())
    finally:
        env.close()


def test_stop_at_budget_ends_the_episode_and_flags_later_steps():
    budget = SimStepBudget(25)
    env = masked_search_env(split="val", budget=budget, stop_at_budget=True, **SMALL)
    try:
        td = env.rollout(50, break_when_any_done=True)
        assert budget.used == 25 == int(td["next", "low_level_steps"].sum())
        assert bool(td["next", "truncated"][-1]) and not td["next", "budget_spent"].any()
        after = env.rand_step(env.reset())["next"]
        assert bool(after["budget_spent"]) and bool(after["done"])
        assert int(after["low_level_steps"]) == 0 and budget.used == 25
    finally:
        env.close()


def test_bad_action_is_refused_clearly():
    env = SemanticSearchEnv(split="val", **SMALL)
    try:
        td = env.reset()
        with pytest.raises(ValueError, match="outside"):
            env.step(td.set("action", torch.tensor(64 * 64)))
        with pytest.raises(ValueError, match="one integer index"):
            env.step(td.set("action", torch.tensor(1.5)))
    finally:
        env.close()


def test_same_episode_as_mass_agent_with_the_same_policy_outputs():
    """The env stepped with the net's argmax cells plays MassAgent(search=learned, argmax)."""
    torch.manual_seed(0)
    net = SemanticSearchPolicy(hidden=16).eval()
    key = _val_task(3)
    task = key.make()
    options = dict(explore_steps=SMALL["explore_steps"], seed=0)

    agent = MassAgent(
        segmenter=GroundTruthSegmenter(),
        search=LearnedSearchPolicy(net=net, argmax=True, goals_per_phase=2),
        **options,
    )
    sim = RearrangeSim(width=48, height=48, privileged=True)
    try:
        record = run_episode(sim, agent, task)
    finally:
        sim.close()

    env = SemanticSearchEnv(tasks=[key], **SMALL)
    try:
        td = env.reset()
        cells = []
        while True:
            with torch.no_grad():
                logits = net(td["observation"][None])[0]
            probs = masked_log_probs(logits, td["action_mask"].reshape(logits.shape))
            cells.append(int(probs.flatten().argmax()))
            td = env.step(td.set("action", torch.tensor(cells[-1])))["next"]
            if td["done"].item():
                break
        steps = env.low.base_env.sim.steps_per_phase
    finally:
        env.close()
    assert len(cells) == 4
    assert (record["steps_walkthrough"], record["steps_unshuffle"]) == tuple(steps)
    for name in ("prop_fixed_strict", "num_fixed", "end_energy", "prop_changed_seen_unshuffle"):
        assert np.isclose(record[name], td["info", name].item()), name


def test_a_masked_categorical_policy_picks_only_reachable_cells():
    from tensordict.nn import TensorDictModule
    from torchrl.modules import MaskedCategorical, ProbabilisticActor

    torch.manual_seed(0)
    env = masked_search_env(split="val", **SMALL)
    net = SemanticSearchPolicy(hidden=8, dilations=(1,))
    actor = ProbabilisticActor(
        TensorDictModule(
            lambda x: net(x).flatten(-2), in_keys=["observation"], out_keys=["logits"]
        ),
        in_keys={"logits": "logits", "mask": "action_mask"},
        distribution_class=MaskedCategorical,
        spec=env.action_spec,
    )
    try:
        with torch.no_grad():
            td = env.rollout(4, actor)
    finally:
        env.close()
    assert td["action_mask"].gather(1, td["action"][:, None]).all()
