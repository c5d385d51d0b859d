"""The MaSS episode figure: title with the metrics, the legend in the colours drawn, a PNG."""

from __future__ import annotations

import types

import matplotlib.image as mpimg
import numpy as np

from envs import CLASSES, split_tasks
from mass_rl.evaluation import show_agent
from mass_rl.mapping import SemanticVoxelMap

RECORD = {
    "id": "val/bedroom/2/24",
    "agent": {"name": "mass", "perception": {"name": "gt"}, "search": {"name": "oracle"}},
    "success": 0.0,
    "prop_fixed_strict": 0.5,
    "energy_prop": 0.25,
    "num_fixed": 1,
    "num_initially_misplaced": 2,
    "disagreements": 3,
    "disagreement_precision": None,
    "failure_missed": 1,
    "failure_rearrange": 0,
}


def test_the_title_holds_the_agent_and_the_metrics():
    head, scores, found = show_agent._title("", RECORD).splitlines()
    assert head == "val/bedroom/2/24: agent=mass perception=gt search=oracle"
    assert "prop_fixed_strict 0.50" in scores and "energy_prop 0.25" in scores
    assert "fixed 1, of misplaced 2" in scores
    assert "precision n/a" in found and found.endswith("failures: missed")


def test_the_legend_uses_the_colours_the_fixes_are_drawn_in():
    labels = {h.get_label(): h.get_color() for h in show_agent._findings_handles()}
    assert labels["found opened/closed: toggled back"] == show_agent.FIX_COLORS["toggled"]
    assert labels["found moved: put back (now -> goal)"] == show_agent.FIX_COLORS["placed"]


def test_an_episode_figure_with_the_ground_truth(tmp_path):
    k = np.array([[16.0, 0, 15.5], [0, 16, 15.5], [0, 0, 1]], np.float32)
    pose = np.array([0.0, 0.0, 1.5, 0.0, 0.3], np.float32)
    maps = [SemanticVoxelMap(num_classes=len(CLASSES)) for _ in range(2)]
    for vmap in maps:
        vmap.update(np.full((32, 32), 2.0, np.float32), k, pose, class_index=np.ones((32, 32), int))
    agent = types.SimpleNamespace(maps=maps, detection=None)
    task = next(key for key in split_tasks("val") if key.episode_index % 10 == 3).make()
    path = show_agent.save_ground_truth_figure(
        agent, tmp_path / "f" / "e.png", task=task, record=RECORD
    )
    image = mpimg.imread(path)
    assert image.shape[1] > 1000 and float(np.std(image[..., :3])) > 0.05
