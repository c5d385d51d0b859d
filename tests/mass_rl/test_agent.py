"""MassAgent end to end: a short episode on a small room, and its argument checks."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from envs import RearrangeSim, split_tasks
from envs.sim.actions import action_index
from mass_rl.agent import PICKUPABLE, MassAgent
from mass_rl.evaluation.ground_truth import (
    ground_truth_changes,
    ground_truth_openables,
    ground_truth_scores,
)
from mass_rl.evaluation.runner import run_episode
from mass_rl.perception import GroundTruthSegmenter
from mass_rl.rearrange import DisagreementScorer
from mass_rl.search import make_search_policy


def _oracle_agent(task, **options) -> MassAgent:
    moved = ground_truth_changes(task)
    targets = {0: [m.goal_position for m in moved], 1: [m.current_position for m in moved]}
    return MassAgent(
        segmenter=GroundTruthSegmenter(),
        search=make_search_policy("oracle", targets=targets),
        **options,
    )


def _score(agent: MassAgent, task) -> dict:
    """The evaluation's ground-truth scores (evaluate.py's, for agent=mass)."""
    return ground_truth_scores(task, agent.disagreements)


def test_gt_segmentation_and_oracle_search_put_an_object_back():
    task = next(k for k in split_tasks("val") if k.id == "val/bedroom/2/24").make()
    sim = RearrangeSim(width=96, height=96, privileged=True)
    agent = _oracle_agent(task)
    try:
        record = run_episode(sim, agent, task, score=_score)
    finally:
        sim.close()
    assert record["steps_walkthrough"] < 250 and record["steps_unshuffle"] < 500, "ends with done"
    assert record["num_fixed"] >= 1 and record["prop_fixed_strict"] > 0
    assert record["disagreements"] >= 1 and record["disagreement_precision"] > 0
    assert record["fixes"] and {"kind", "class", "status", "attempts"} <= set(record["fixes"][0])
    statuses = {fix["status"] for fix in record["fixes"]}
    assert "placed" in statuses
    assert record["failure_missed"] in (0, 1) and record["failure_out_of_time"] == 0
    # The agent reports its disagreements; the evaluation scores them, the agent cannot.
    assert record["disagreements"] == len(agent.disagreements)
    moved, opened = ground_truth_changes(task), ground_truth_openables(task)
    score = DisagreementScorer()(agent.disagreements, moved, opened)
    assert record["disagreement_precision"] == score["precision"]
    assert record["disagreement_recall"] == score["recall"]
    assert record["failure_wrongly_flagged"] == int(score["false_positives"] > 0)
    assert not {"disagreement_precision", "failure_missed"} & set(agent.episode_record())


def test_the_agent_takes_no_ground_truth():
    """Ground truth stays out of the agent: no argument or attribute carries it (issue 20)."""
    agent = _oracle_agent(split_tasks("val")[0].make())
    names = [*inspect.signature(MassAgent).parameters, *vars(agent)]
    assert not [name for name in names if "oracle" in name or "truth" in name]


class _FullRecomputeAgent(MassAgent):
    """The agent as it was: each step, the whole map's grids and the full disk test."""

    def reset(self, obs):
        super().reset(obs)
        trav = self.traversability
        trav._cells_near = lambda columns: np.arange(trav.lattice.num_nodes)  # the full test

    def _update_traversability(self, phase):
        vmap = self.maps[phase]
        self.traversability.update(
            vmap.obstacles(ignore_classes=PICKUPABLE), seen=vmap.seen_columns()
        )


@pytest.mark.parametrize("map_options", [{}, {"carve_free_space": True}])
def test_incremental_grids_act_exactly_as_the_full_recompute(map_options):
    """Both phases (a short walkthrough), fed the same observations: the same steps."""
    options = dict(explore_steps=(15, 15), map_options=map_options)
    agents = [
        cls(segmenter=GroundTruthSegmenter(), search=make_search_policy("frontier"), **options)
        for cls in (MassAgent, _FullRecomputeAgent)
    ]
    sim = RearrangeSim(width=64, height=64, privileged=True)
    try:
        obs = sim.reset(split_tasks("val")[0].make())
        for agent in agents:
            agent.reset(obs)
        phases = set()
        for _ in range(40):
            new, old = agents
            action = new.act(obs)
            assert old.act(obs) == action
            phase = new._phase
            assert np.array_equal(new.traversability.free, old.traversability.free)
            assert np.array_equal(new.traversability.seen, old.traversability.seen)
            phases.add(phase)
            obs, _, done, _ = sim.step(action)
            if done:
                break
    finally:
        sim.close()
    assert phases == {0, 1}


def test_bad_arguments_are_refused():
    search = make_search_policy("frontier")
    with pytest.raises(TypeError, match="segmenter"):
        MassAgent(segmenter="gt", search=search)
    with pytest.raises(TypeError, match="search"):
        MassAgent(segmenter=GroundTruthSegmenter(), search="frontier")
    with pytest.raises(ValueError, match="explore_steps"):
        MassAgent(segmenter=GroundTruthSegmenter(), search=search, explore_steps=(10,))
    with pytest.raises(ValueError, match="max_goal_steps"):
        MassAgent(segmenter=GroundTruthSegmenter(), search=search, max_goal_steps=0)
    with pytest.raises(TypeError, match="maps"):
        MassAgent(segmenter=None, search=search, maps="not callable")


def test_max_goal_steps_bounds_each_goal_and_goal_requests_pause():
    """Each goal gets at most K moves and 3 turns; with pause_at_goals, requests come out."""
    from mass_rl.agent import GoalRequest
    from mass_rl.search import ExternalSearchPolicy

    search = ExternalSearchPolicy(goals_per_phase=3)
    agent = MassAgent(segmenter=GroundTruthSegmenter(), search=search, max_goal_steps=2)
    sim = RearrangeSim(width=48, height=48, privileged=True)
    try:
        obs = sim.reset(split_tasks("val")[0].make())
        agent.reset(obs)
        agent.observe(obs)
        steps_per_goal = []
        while agent.phase == 0:
            decision = agent.decide(pause_at_goals=True)
            if isinstance(decision, GoalRequest):
                assert decision.phase == 0 and search.budget.remaining(0) > 0
                search.set_goal((63, 63))  # a far corner: never reached in 2 moves
                steps_per_goal.append(0)
                continue
            steps_per_goal[-1] += 1
            obs, _, _, _ = sim.step(action_index(decision))
            agent.observe(obs)
    finally:
        sim.close()
    assert len(steps_per_goal) == 3, "three goals, then done"
    assert all(steps <= 2 + 3 for steps in steps_per_goal[:-1])
    assert steps_per_goal[-1] <= 2 + 3 + 1, "the last goal's look-around, then done"
