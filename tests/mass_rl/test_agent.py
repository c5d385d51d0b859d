"""MassAgent end to end: a short episode on a small room, and its argument checks."""

from __future__ import annotations

import pytest

from envs import RearrangeSim, split_tasks
from mass_rl.agent import MassAgent
from mass_rl.evaluation.ground_truth import ground_truth_changes, ground_truth_openables
from mass_rl.evaluation.runner import run_episode
from mass_rl.perception import GroundTruthSegmenter
from mass_rl.search import make_search_policy


def _oracle_agent(task, **options) -> MassAgent:
    moved, opened = ground_truth_changes(task), ground_truth_openables(task)
    targets = {0: [m.goal_position for m in moved], 1: [m.current_position for m in moved]}
    return MassAgent(
        segmenter=GroundTruthSegmenter(),
        search=make_search_policy("oracle", targets=targets),
        ground_truth=(moved, opened),
        **options,
    )


def test_gt_segmentation_and_oracle_search_put_an_object_back():
    task = next(k for k in split_tasks("val") if k.id == "val/bedroom/2/24").make()
    sim = RearrangeSim(width=96, height=96, privileged=True)
    try:
        record = run_episode(sim, _oracle_agent(task), task)
    finally:
        sim.close()
    assert record["steps_walkthrough"] < 250 and record["steps_unshuffle"] < 500, "ends with done"
    assert record["num_fixed"] >= 1 and record["prop_fixed_strict"] > 0
    assert record["disagreements"] >= 1 and record["disagreement_precision"] > 0
    assert record["fixes"] and {"kind", "class", "status", "attempts"} <= set(record["fixes"][0])
    statuses = {fix["status"] for fix in record["fixes"]}
    assert "placed" in statuses
    assert record["failure_missed"] in (0, 1) and record["failure_out_of_time"] == 0


def test_bad_arguments_are_refused():
    search = make_search_policy("frontier")
    with pytest.raises(TypeError, match="segmenter"):
        MassAgent(segmenter="gt", search=search)
    with pytest.raises(TypeError, match="search"):
        MassAgent(segmenter=GroundTruthSegmenter(), search="frontier")
    with pytest.raises(ValueError, match="explore_steps"):
        MassAgent(segmenter=GroundTruthSegmenter(), search=search, explore_steps=(10,))
