"""make_search_policy: names, options and errors."""

from __future__ import annotations

import pytest

from mass_rl.search import (
    SEARCH_POLICIES,
    FrontierSearchPolicy,
    LearnedSearchPolicy,
    OracleSearchPolicy,
    RandomSearchPolicy,
    SearchPolicy,
    make_search_policy,
)


@pytest.mark.parametrize(
    ("name", "cls"),
    [
        ("random", RandomSearchPolicy),
        ("frontier", FrontierSearchPolicy),
        ("oracle", OracleSearchPolicy),
    ],
)
def test_each_name_builds_its_policy(name, cls):
    policy = make_search_policy(name, goals_per_phase=3)
    assert type(policy) is cls and isinstance(policy, SearchPolicy)
    assert policy.budget.goals_per_phase == 3


def test_options_reach_the_policy():
    policy = make_search_policy("oracle", targets={0: [(1.0, 0.0, 0.8)]}, max_distance=1.0)
    assert policy.max_distance == 1.0


def test_an_unknown_name_lists_the_valid_ones():
    with pytest.raises(
        ValueError, match="'learnt'; valid names: frontier, learned, oracle, random"
    ):
        make_search_policy("learnt")
    assert sorted(SEARCH_POLICIES) == ["frontier", "learned", "oracle", "random"]


def test_learned_needs_its_checkpoint_or_net():
    with pytest.raises(ValueError, match="exactly one of checkpoint= and net="):
        make_search_policy("learned")
    assert type(make_search_policy("learned", checkpoint="checkpoints/search.pt")) is (
        LearnedSearchPolicy
    )


def test_an_unknown_option_is_a_type_error():
    with pytest.raises(TypeError, match="targets"):
        make_search_policy("random", targets={})
