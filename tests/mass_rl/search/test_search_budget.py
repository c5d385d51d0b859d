"""SearchBudget's counting, and how a policy's answers spend it."""

from __future__ import annotations

import pytest

from mass_rl.budget import BudgetExceededError
from mass_rl.search import RandomSearchPolicy, SearchBudget


def test_goals_are_counted_per_phase_and_restored_by_reset():
    budget = SearchBudget(goals_per_phase=2)
    budget.spend(0)
    budget.spend(0)
    assert (budget.used(0), budget.remaining(0), budget.remaining(1)) == (2, 0, 2)
    with pytest.raises(BudgetExceededError, match="all 2 navigation goals"):
        budget.spend(0)
    assert budget.used(0) == 2, "a refused spend counts nothing"
    budget.reset()
    assert budget.remaining(0) == budget.remaining(1) == 2


def test_the_default_is_the_papers_five_goals():
    assert SearchBudget().goals_per_phase == 5
    assert RandomSearchPolicy().budget.goals_per_phase == 5


@pytest.mark.parametrize("bad", [-1, 2.5, True, "5"])
def test_a_bad_allowance_is_refused(bad):
    with pytest.raises(ValueError, match="goals_per_phase"):
        SearchBudget(goals_per_phase=bad)


@pytest.mark.parametrize("bad", [2, -1, 0.0, "0", None])
def test_a_bad_phase_is_refused(bad):
    with pytest.raises(ValueError, match="phase must be 0"):
        SearchBudget().remaining(bad)


def test_each_answer_spends_a_goal_until_none_is_left(open_room, at):
    policy = RandomSearchPolicy(goals_per_phase=3)
    policy.reset(seed=0)
    ask = dict(vmap=None, traversability=open_room, pose=at((0, 0)))
    answers = [policy.next_goals(**ask, phase=0) for _ in range(4)]
    assert [len(goals) for goals in answers] == [1, 1, 1, 0]
    assert len(policy.next_goals(**ask, phase=1)) == 1, "the unshuffle phase has its own budget"
    policy.reset(seed=0)
    assert policy.budget.remaining(0) == 3


def test_an_empty_answer_spends_nothing(room, at):
    boxed_in = room("?#??????", "#???????", *["?" * 8] * 6)
    policy = RandomSearchPolicy(goals_per_phase=1)
    policy.reset(seed=0)
    assert policy.next_goals(vmap=None, traversability=boxed_in, pose=at((0, 0)), phase=0) == []
    assert policy.budget.remaining(0) == 1


def test_zero_goals_turn_exploration_off(open_room, at):
    policy = RandomSearchPolicy(goals_per_phase=0)
    policy.reset(seed=0)
    assert policy.next_goals(vmap=None, traversability=open_room, pose=at((0, 0)), phase=0) == []
