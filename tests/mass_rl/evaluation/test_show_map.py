"""The walkthrough-map figure: an oracle walkthrough, a map inside the room, a PNG, a video."""

from __future__ import annotations

import math

import cv2
import matplotlib.image as mpimg
import numpy as np
import torch
from torchrl.envs import TransformedEnv

from envs import CLASS_INDEX, RearrangeEnv, TaskKey
from mass_rl.evaluation.ground_truth import start_frame
from mass_rl.evaluation.show_map import (
    FILE,
    VIDEO_FILE,
    main,
    oracle_coverage_walkthrough,
    render_oracle_walkthrough_map,
)
from mass_rl.evaluation.top_down import top_down_classes, top_down_rgb
from mass_rl.transforms import ground_truth_map_transform

KEY = TaskKey("val", "bedroom", 0, 20, 0)


def test_walkthrough_map_lies_inside_the_room_and_finds_its_furniture():
    env = TransformedEnv(
        RearrangeEnv(tasks=KEY, width=48, height=48, privileged=True),
        ground_truth_map_transform(),
    )
    actions = []
    try:
        steps = oracle_coverage_walkthrough(
            env, env.reset(), on_step=lambda td, name: actions.append(name)
        )
        assert 10 < steps <= 250 and env.base_env.sim.phase == 1
        assert len(actions) == steps - 1 and "done" not in actions  # done: the unshuffle's
        vmap, task = env.transform.voxel_map(0, 0), env.base_env.sim.task
    finally:
        env.close()
    x, y, yaw = start_frame(task)
    rel = vmap.centers[:, :2].double()
    c, s = math.cos(yaw), math.sin(yaw)
    world = torch.stack([x + c * rel[:, 0] - s * rel[:, 1], y + s * rel[:, 0] + c * rel[:, 1]], 1)
    margin = 0.15  # walls have thickness; a voxel is 5 cm
    assert world[:, 0].min() > -margin and world[:, 0].max() < task.scene.width + margin
    assert world[:, 1].min() > -margin and world[:, 1].max() < task.scene.depth + margin
    bed = vmap.class_voxels(CLASS_INDEX["bed"], threshold=0.3)
    assert len(bed) > 0, "the coverage walkthrough sees the bed"

    # The pictures' classes are the map's own top-down argmax, computed from the voxels.
    classes, seen = top_down_classes(vmap)
    top = vmap.top_down().numpy()
    np.testing.assert_array_equal(classes, np.where(top.max(0) > 0, top.argmax(0), -1))
    assert seen[classes >= 0].all() and (seen & (classes < 0)).any()  # and seen floor
    image, extent, shown = top_down_rgb(vmap, window=(-1.0, 1.0, -0.5, 0.5))
    assert image.shape == (20, 40, 3) and extent == (-1.0, 1.0, -0.5, 0.5)
    assert CLASS_INDEX["bed"] in top_down_rgb(vmap)[2]


def test_render_writes_a_nonblank_png_and_a_video(tmp_path):
    path, video = render_oracle_walkthrough_map(
        KEY, tmp_path / "out", width=32, height=32, video=True
    )
    assert path.name == FILE and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = mpimg.imread(path)
    assert image.shape[1] > 1000 and float(np.std(image[..., :3])) > 0.05
    assert video.name == VIDEO_FILE
    capture = cv2.VideoCapture(str(video))
    # The reset's frame and one per step before done; the map panel beside the views.
    assert 10 < capture.get(cv2.CAP_PROP_FRAME_COUNT) < 250
    assert capture.get(cv2.CAP_PROP_FRAME_WIDTH) > 2 * 32


def test_bad_arguments_exit_2(capsys):
    assert main(["scene=999"]) == 2
    assert "scene" in capsys.readouterr().err
