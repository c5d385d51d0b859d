"""Semantic search: where the agent goes next while it explores, learned or not.

A :class:`SearchPolicy` turns the current phase's map, the traversability
and the agent's pose into the next navigation goals (cells or viewpoints,
for :meth:`~mass_rl.navigation.PathFollower.set_goals`), at most
``goals_per_phase`` times a phase (:class:`SearchBudget`; paper: 5). The
contract of ``reset`` and ``next_goals`` is in :mod:`~mass_rl.search.policy`.
Baselines: :class:`RandomSearchPolicy` (uniform over reachable cells),
:class:`FrontierSearchPolicy` (the nearest frontier) and the privileged
:class:`OracleSearchPolicy` (the paper's "GT Semantic Search").
:class:`TopDownCells` maps cells of ``SemanticVoxelMap.top_down`` (and draws
from a categorical over them, as the learned policy, paper Eq. 2, outputs)
to lattice cells. :func:`make_search_policy` builds a policy by name.

The learned search (paper, Section 3, Eq. 2): :func:`search_observation`
(what a search policy sees), :class:`SemanticSearchPolicy` (the CNN, one
logit per cell), :class:`LearnedSearchPolicy` (it behind the interface),
:func:`oracle_expert_distribution` (the privileged imitation target),
:mod:`~mass_rl.search.dataset` and :mod:`~mass_rl.search.imitation`
(``train.py algo=bc``). :class:`SemanticSearchEnv` is the search as a
high-level torchrl action space (:func:`masked_search_env` behind
``ActionMask``), its goals handed to ``MassAgent`` by
:class:`ExternalSearchPolicy`.

Examples:
    >>> from mass_rl.navigation import LatticePose, Traversability
    >>> policy = make_search_policy("random", goals_per_phase=2)
    >>> policy.reset(seed=7)
    >>> trav, pose = Traversability(), LatticePose((0, 0), 0, 1, True)
    >>> [len(policy.next_goals(vmap=None, traversability=trav, pose=pose, phase=0))
    ...  for _ in range(3)]
    [1, 1, 0]
    >>> policy.budget.remaining(0), policy.budget.remaining(1)
    (0, 2)
"""

from __future__ import annotations

from mass_rl.search.budget import PHASES, SearchBudget
from mass_rl.search.env import SemanticSearchEnv, masked_search_env
from mass_rl.search.exploration import FrontierSearchPolicy, RandomSearchPolicy
from mass_rl.search.external import ExternalSearchPolicy
from mass_rl.search.learned import LearnedSearchPolicy
from mass_rl.search.network import (
    SemanticSearchPolicy,
    load_search_checkpoint,
    masked_log_probs,
    save_search_checkpoint,
)
from mass_rl.search.observation import (
    SEARCH_CELL_SIZE,
    SEARCH_PLANES,
    context_observation,
    search_observation,
)
from mass_rl.search.oracle import EXPERT_SIGMA, OracleSearchPolicy, oracle_expert_distribution
from mass_rl.search.policy import Goal, SearchContext, SearchPolicy
from mass_rl.search.registry import SEARCH_POLICIES, make_search_policy
from mass_rl.search.top_down import TopDownCells

__all__ = [
    "EXPERT_SIGMA",
    "ExternalSearchPolicy",
    "PHASES",
    "SEARCH_CELL_SIZE",
    "SEARCH_PLANES",
    "SEARCH_POLICIES",
    "FrontierSearchPolicy",
    "Goal",
    "LearnedSearchPolicy",
    "OracleSearchPolicy",
    "RandomSearchPolicy",
    "SearchBudget",
    "SearchContext",
    "SearchPolicy",
    "SemanticSearchEnv",
    "SemanticSearchPolicy",
    "TopDownCells",
    "context_observation",
    "load_search_checkpoint",
    "make_search_policy",
    "masked_search_env",
    "masked_log_probs",
    "oracle_expert_distribution",
    "save_search_checkpoint",
    "search_observation",
]
