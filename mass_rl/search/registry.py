"""Search policies by name, for configs: ``make_search_policy("frontier", goals_per_phase=5)``."""

from __future__ import annotations

from mass_rl.search.exploration import FrontierSearchPolicy, RandomSearchPolicy
from mass_rl.search.learned import LearnedSearchPolicy
from mass_rl.search.oracle import OracleSearchPolicy
from mass_rl.search.policy import SearchPolicy

__all__ = ["SEARCH_POLICIES", "make_search_policy"]

# Name -> class; a new policy adds its entry here.
SEARCH_POLICIES: dict[str, type[SearchPolicy]] = {
    "frontier": FrontierSearchPolicy,
    "learned": LearnedSearchPolicy,
    "oracle": OracleSearchPolicy,
    "random": RandomSearchPolicy,
}


def make_search_policy(name: str, **options) -> SearchPolicy:
    """Build the search policy registered as ``name``.

    Args:
        name: one of :data:`SEARCH_POLICIES`: ``frontier``, ``learned``, ``oracle``, ``random``.
        **options: the policy's keyword options, e.g. ``goals_per_phase``.

    Returns:
        The policy (call its ``reset(seed=...)`` before use).

    Raises:
        ValueError: for an unknown name.
        TypeError: for an option the policy does not take.

    Examples:
        >>> make_search_policy("frontier", goals_per_phase=3).budget.goals_per_phase
        3
        >>> make_search_policy("learnt")
        Traceback (most recent call last):
        ...
        ValueError: unknown search policy 'learnt'; valid names: frontier, learned, oracle, random
    """
    if name not in SEARCH_POLICIES:
        raise ValueError(
            f"unknown search policy {name!r}; valid names: {', '.join(sorted(SEARCH_POLICIES))}"
        )
    return SEARCH_POLICIES[name](**options)
