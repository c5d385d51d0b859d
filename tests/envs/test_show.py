"""Smoke test of envs.show: the episode PNGs are written and are not blank."""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np
import pytest

from envs.show import FILES, class_colors, main, parse_args, render_episode_pngs
from envs.tasks import scene_seeds, split_tasks


def test_render_episode_pngs_writes_three_nonblank_pngs(tmp_path):
    key = next(k for k in split_tasks("val") if k.episode_index % 10 == 3)  # moves and/or opens
    paths = render_episode_pngs(key.make(), tmp_path / "out", width=64, height=64)
    assert [p.name for p in paths] == list(FILES)
    for path in paths:
        assert path.is_file()
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        image = mpimg.imread(path)
        assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
        assert float(np.std(image[..., :3])) > 0.01


def test_parse_args_defaults_and_errors(tmp_path):
    args = parse_args(["split=test", "scene=19", "episode=49", f"out={tmp_path}", "width=32"])
    assert (args["split"], args["scene"], args["episode"], args["width"]) == ("test", 19, 49, 32)
    assert args["height"] == 224 and args["out"] == tmp_path
    for bad, match in [
        (["colour=red"], "unknown key"),
        (["split=dev"], "split must be one of"),
        (["scene=20"], "0..19"),
        (["split=train", "scene=80"], "0..79"),
        (["episode=50"], "0..49"),
        (["episode=three"], "integer"),
        (["scene"], "key=value"),
        (["scene=bedroom/5"], "index 0..4"),
        (["scene=attic/0"], "room_type/index"),
    ]:
        with pytest.raises(ValueError, match=match):
            parse_args(bad)
    assert main(["scene=-1"]) == 2
    # A record's scene, "bedroom/2": the split's bedroom scene 2 (seed 22 in val).
    assert scene_seeds("val")[parse_args(["scene=bedroom/2"])["scene"]] == ("bedroom", 22)


def test_class_colors_are_distinct():
    colors = class_colors()
    assert len(np.unique(colors.round(4), axis=0)) == len(colors)
