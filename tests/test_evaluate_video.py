"""evaluate.py video=true: an MP4 per episode, a frame per step, read back by OpenCV."""

from __future__ import annotations

import json

import cv2

from envs.cli import compose_config
from evaluate import run


def test_video_films_each_episode(tmp_path):
    cfg = compose_config(
        "config",
        [
            "agent=random",
            "episodes=1",
            "env.width=32",
            "env.height=32",
            "env.max_steps_walkthrough=4",
            "env.max_steps_unshuffle=6",
            "video=true",
            f"output_dir={tmp_path}",
        ],
    )
    run(cfg, progress=False)
    record = json.loads((tmp_path / "episodes.jsonl").read_text().splitlines()[0])
    (path,) = (tmp_path / "videos").iterdir()
    assert path.name == record["id"].replace("/", "_") + ".mp4"
    capture = cv2.VideoCapture(str(path))
    steps = record["steps_walkthrough"] + record["steps_unshuffle"]
    assert capture.get(cv2.CAP_PROP_FRAME_COUNT) == steps > 0
    assert capture.get(cv2.CAP_PROP_FRAME_WIDTH) == 32  # no map: the views alone
