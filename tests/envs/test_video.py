"""envs.video: MP4 frames written with OpenCV read back at their size and count."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from envs.video import TITLE_PX, VideoWriter, depth_rgb, tile, titled


def test_a_short_video_reads_back(tmp_path):
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (17, 33, 3), dtype=np.uint8) for _ in range(5)]
    with VideoWriter(tmp_path / "v" / "clip.mp4", fps=5) as video:
        for frame in frames:
            video.write(frame)
    capture = cv2.VideoCapture(str(video.path))
    assert video.frames == int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 5
    # Odd sides are padded to even ones, which the codec needs.
    assert (capture.get(cv2.CAP_PROP_FRAME_WIDTH), capture.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (
        34,
        18,
    )
    with pytest.raises(RuntimeError, match="closed"):
        video.write(frames[0])
    with VideoWriter(tmp_path / "other.mp4") as other:
        other.write(frames[0])
        with pytest.raises(ValueError, match="differs"):
            other.write(frames[0][:8])


def test_panels_tile_with_their_titles():
    depth = np.array([[0.0, 3.0], [6.0, 12.0]], np.float32)
    image = depth_rgb(depth)
    assert image.dtype == np.uint8 and (image[0, 0] == 0).all()  # no hit: black
    assert (image[1, 0] == image[1, 1]).all()  # beyond the range: the last colour
    frame = tile([titled(image, "a"), titled(np.ones((4, 3, 3)), "b")])
    assert frame.shape == (TITLE_PX + 4, 5, 3)
    assert tile([image, image], vertical=True).shape == (4, 2, 3)
