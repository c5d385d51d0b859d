"""Episode videos with a map: a filmed agent writes a frame per action, read back by OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
import torch

from envs import ACTIONS, CLASSES, split_tasks
from envs.video import TITLE_PX
from mass_rl.evaluation.video import VideoAgent, ground_truth_window
from mass_rl.mapping import SemanticVoxelMap

K = np.array([[16.0, 0, 15.5], [0, 16, 15.5], [0, 0, 1]], np.float32)


class MappingAgent:
    """Turns left, fusing each depth frame (a wall 2 m ahead, class 1) into its phase's map."""

    def __init__(self):
        self.maps = [SemanticVoxelMap(num_classes=len(CLASSES)) for _ in range(2)]
        self.found = "nothing"

    def reset(self, obs):
        del obs

    def act(self, obs):
        labels = torch.ones(32, 32, dtype=torch.long)
        self.maps[int(obs["phase"])].update(obs["depth"], K, obs["pose"], class_index=labels)
        return ACTIONS.index("rotate_left")


def observation(phase: int, yaw: float) -> dict:
    return {
        "rgb": np.full((32, 32, 3), 90, np.uint8),
        "depth": np.full((32, 32), 2.0, np.float32),
        "pose": np.array([0.0, 0.0, 1.5, yaw, 0.0], np.float32),
        "phase": np.array(phase),
    }


def test_a_filmed_agent_writes_a_frame_per_action_and_forwards_the_rest(tmp_path):
    agent = VideoAgent(MappingAgent(), tmp_path / "v.mp4", window=(-3.0, 3.0, -2.0, 2.0))
    agent.reset(observation(0, 0.0))
    actions = [agent.act(observation(phase, k * np.pi / 2)) for phase in (0, 1) for k in range(3)]
    assert actions == [ACTIONS.index("rotate_left")] * 6
    assert agent.found == "nothing" and agent.maps[1].num_voxels > 0  # forwarded
    path = agent.close()
    capture = cv2.VideoCapture(str(path))
    assert capture.get(cv2.CAP_PROP_FRAME_COUNT) == 6
    # The bar on top of RGB over depth, beside the map panel (6 m x 4 m at the same height).
    height = 2 * (32 + TITLE_PX) + TITLE_PX
    assert capture.get(cv2.CAP_PROP_FRAME_HEIGHT) == height
    map_rows = height - 2 * TITLE_PX
    assert capture.get(cv2.CAP_PROP_FRAME_WIDTH) == 32 + round(map_rows * 6 / 4)
    ok, frame = capture.read()
    assert ok and float(frame.std()) > 10


def test_the_window_holds_the_room_in_the_start_frame():
    task = split_tasks("val")[0].make()
    x0, x1, y0, y1 = ground_truth_window(task, margin=0.0)
    assert sorted([x1 - x0, y1 - y0]) == sorted([task.scene.width, task.scene.depth])
