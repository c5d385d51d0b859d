"""Episode videos: frames tiled from titled panels (views, maps), written as MP4 by OpenCV.

Frames are RGB ``uint8`` arrays; :class:`VideoWriter` converts them to the
BGR OpenCV writes, with the ``mp4v`` codec every OpenCV wheel carries.

Examples:
    >>> import numpy as np
    >>> rgb = np.zeros((32, 32, 3), np.uint8)
    >>> depth = np.ones((32, 32), np.float32)
    >>> frame = tile([titled(rgb, "RGB"), titled(depth_rgb(depth), "depth")])
    >>> with VideoWriter("/tmp/doctest.mp4", fps=5) as video:
    ...     video.write(frame)
    >>> video.frames
    1
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import cv2
import matplotlib
import numpy as np

__all__ = [
    "FPS",
    "MAX_DEPTH",
    "TITLE_PX",
    "VideoWriter",
    "depth_rgb",
    "draw_agent",
    "fit_height",
    "tile",
    "titled",
]

FPS = 10  # frames per second: one frame per simulator step
# Depth colours span a fixed range, so a colour means the same distance in every frame.
MAX_DEPTH = 6.0
TITLE_PX = 16  # rows of the bar titled() puts above a panel
_FONT = cv2.FONT_HERSHEY_SIMPLEX
AGENT_COLOR = (25, 25, 160)  # RGB: navy


class VideoWriter:
    """An MP4 file (codec ``mp4v``) written one RGB frame at a time.

    The first frame fixes the size; frames are padded with black to even
    sides, which the codec needs. Use it as a context manager, or call
    :meth:`close`.

    Args:
        path: the ``.mp4`` to write (its folder is created).
        fps: keyword-only; frames per second.
    """

    def __init__(self, path: str | Path, *, fps: float = FPS):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fps = float(fps)
        self.frames = 0
        self._writer: cv2.VideoWriter | None = None
        self._size: tuple[int, int] | None = None
        self._closed = False

    def write(self, frame: np.ndarray) -> None:
        """Append an RGB ``uint8`` frame ``(H, W, 3)`` of the first frame's size.

        Raises:
            ValueError: for a frame of another size or layout.
            RuntimeError: if OpenCV cannot open the file for writing, or it is closed.
        """
        if self._closed:
            raise RuntimeError(f"{self.path} is closed")
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise ValueError(f"frames are (H, W, 3) uint8, got {frame.shape} {frame.dtype}")
        height, width = frame.shape[:2]
        if self._writer is None:
            self._open(width, height)
        if (width, height) != self._size:
            raise ValueError(f"frame {width}x{height} differs from the first, {self._size}")
        even = np.zeros((height + height % 2, width + width % 2, 3), np.uint8)
        even[:height, :width] = frame
        self._writer.write(cv2.cvtColor(even, cv2.COLOR_RGB2BGR))
        self.frames += 1

    def _open(self, width: int, height: int) -> None:
        size = (width + width % 2, height + height % 2)
        writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, size)
        if not writer.isOpened():
            raise RuntimeError(f"OpenCV cannot write {self.path} with the mp4v codec")
        self._writer, self._size = writer, (width, height)

    def close(self) -> Path:
        """Finish the file; returns its path."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        self._closed = True
        return self.path

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def depth_rgb(depth: np.ndarray, *, max_depth: float = MAX_DEPTH) -> np.ndarray:
    """Planar depth as a viridis ``uint8`` image over ``[0, max_depth]``; black where no hit.

    Args:
        depth: ``(H, W)`` metres, 0 where the ray hit nothing.
        max_depth: keyword-only; the distance of the last colour.

    Returns:
        ``(H, W, 3)`` ``uint8``.
    """
    lut = (matplotlib.colormaps["viridis"](np.linspace(0, 1, 256))[:, :3] * 255).astype(np.uint8)
    level = np.clip(np.asarray(depth) / max_depth, 0, 1) * 255
    image = lut[level.astype(np.uint8)]
    image[np.asarray(depth) <= 0] = 0
    return image


def titled(image: np.ndarray, title: str) -> np.ndarray:
    """``image`` (``uint8`` RGB, or float in ``[0, 1]``) under a black bar holding ``title``."""
    if image.dtype != np.uint8:
        image = (np.clip(image, 0, 1) * 255).astype(np.uint8)
    bar = np.zeros((TITLE_PX, image.shape[1], 3), np.uint8)
    cv2.putText(bar, title, (3, TITLE_PX - 5), _FONT, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
    return np.concatenate([bar, image])


def fit_height(image: np.ndarray, height: int) -> np.ndarray:
    """``image`` scaled to ``height`` rows, keeping its aspect (nearest: class colours stay)."""
    width = max(1, round(image.shape[1] * height / image.shape[0]))
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_NEAREST)


def tile(panels: Sequence[np.ndarray], *, vertical: bool = False) -> np.ndarray:
    """Panels side by side (or stacked), padded with black to a common height (width).

    Args:
        panels: ``uint8`` RGB images.
        vertical: keyword-only; stack top to bottom instead of left to right.

    Returns:
        One ``uint8`` RGB image.
    """
    axis = 0 if vertical else 1
    span = max(p.shape[1 - axis] for p in panels)
    padded = []
    for panel in panels:
        pad = [(0, 0), (0, 0), (0, 0)]
        pad[1 - axis] = (0, span - panel.shape[1 - axis])
        padded.append(np.pad(panel, pad))
    return np.concatenate(padded, axis=axis)


def draw_agent(image: np.ndarray, centre: Sequence[float], yaw: float, *, radius: int) -> None:
    """Draw the agent into ``image`` (in place): a disc, and a line along its heading.

    Args:
        image: ``uint8`` RGB.
        centre: ``(column, row)`` pixel of the agent.
        yaw: heading, radians counter-clockwise from the image's +column axis
            (rows grow downwards, so +y in the world is up).
        radius: keyword-only; the disc's radius in pixels (the line is twice as long).
    """
    cx, cy = (round(float(v)) for v in centre)
    tip = (round(cx + 2 * radius * math.cos(yaw)), round(cy - 2 * radius * math.sin(yaw)))
    cv2.circle(image, (cx, cy), radius, AGENT_COLOR, -1, cv2.LINE_AA)
    cv2.line(image, (cx, cy), tip, AGENT_COLOR, 2, cv2.LINE_AA)
