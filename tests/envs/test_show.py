"""Smoke test of envs.show: the episode PNGs and video are written and are not blank."""

from __future__ import annotations

import cv2
import matplotlib.image as mpimg
import numpy as np
import pytest

from envs.cli import ConfigError, compose_config
from envs.show import (
    FILES,
    VIDEO,
    class_colors,
    episode_options,
    main,
    render_episode_pngs,
    render_episode_video,
)
from envs.tasks import scene_seeds, split_tasks
from envs.video import TITLE_PX

KEY = next(k for k in split_tasks("val") if k.episode_index % 10 == 3)  # moves and/or opens


def test_render_episode_pngs_writes_three_nonblank_pngs(tmp_path):
    paths = render_episode_pngs(KEY.make(), tmp_path / "out", width=64, height=64)
    assert [p.name for p in paths] == list(FILES)
    for path in paths:
        assert path.is_file()
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        image = mpimg.imread(path)
        assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
        assert float(np.std(image[..., :3])) > 0.01


def test_the_episode_video_has_a_frame_per_step(tmp_path):
    path = render_episode_video(KEY.make(), tmp_path / VIDEO, width=32, height=32, progress=False)
    video = cv2.VideoCapture(str(path))
    frames = []
    while (frame := video.read()[1]) is not None:
        frames.append(frame)
    # The reset's frame, then one per expert step: both phases of a solved episode.
    assert len(frames) == int(video.get(cv2.CAP_PROP_FRAME_COUNT)) > 10
    # A bar on top, over the RGB, depth and segmentation stacked, beside the plan.
    assert frames[0].shape[0] == 3 * (32 + TITLE_PX) + TITLE_PX
    assert frames[0].shape[1] > 2 * 32
    assert float(np.std(frames[-1])) > 10


def options(*overrides: str) -> dict:
    return episode_options(compose_config("show", overrides))


def test_options_defaults_and_errors(tmp_path):
    args = options("split=test", "scene=19", "episode=49", f"out={tmp_path}", "width=32")
    assert (args["split"], args["scene"], args["episode"], args["width"]) == ("test", 19, 49, 32)
    assert args["height"] == 224 and args["out"] == tmp_path and args["video"] is False
    assert str(options("scene=3", "episode=1")["out"]) == "show/val-3-1"
    for bad, match in [
        (["split=dev"], "split must be one of"),
        (["scene=20"], "0..19"),
        (["split=train", "scene=80"], "0..79"),
        (["episode=50"], "0..49"),
        (["episode=three"], "integer"),
        (["scene=bedroom/5"], "index 0..4"),
        (["scene=attic/0"], "room_type/index"),
        (["video=maybe"], "true or false"),
        (["out="], "folder"),
    ]:
        with pytest.raises(ConfigError, match=match):
            options(*bad)
    for bad, match in [(["colour=red"], "colour.*valid options: split"), (["scene"], "scene")]:
        with pytest.raises(ConfigError, match=match):
            options(*bad)
    # A record's scene, "bedroom/2": the split's bedroom scene 2 (seed 22 in val).
    assert scene_seeds("val")[options("scene=bedroom/2")["scene"]] == ("bedroom", 22)


def test_bad_options_exit_2(capsys):
    assert main(["scene=-1"]) == 2
    assert main(["colour=red"]) == 2
    assert capsys.readouterr().err.count("error: ") == 2


def test_class_colors_are_distinct():
    colors = class_colors()
    assert len(np.unique(colors.round(4), axis=0)) == len(colors)
