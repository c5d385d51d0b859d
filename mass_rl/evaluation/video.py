"""Episode videos with a semantic map: the agent's views beside its map as it grows (MP4).

``evaluate.py video=true`` wraps each episode's agent in :class:`VideoAgent`,
which draws a frame per step into ``output_dir/videos/<episode>.mp4``;
``python -m mass_rl.evaluation.show_map video=true`` records its oracle
walkthrough with :class:`MapVideo`. A frame: the RGB and depth the agent
sees, stacked, beside the current phase's map seen from above
(:func:`~mass_rl.evaluation.top_down.top_down_rgb`: class colours, seen floor,
never seen) with the agent on it; a bar on top names the phase, the step and
the action.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from envs import ACTIONS
from envs.scenes.layout import AGENT_RADIUS
from envs.video import FPS, TITLE_PX, VideoWriter, depth_rgb, draw_agent, fit_height, tile, titled
from mass_rl.evaluation.ground_truth import to_agent_frame
from mass_rl.evaluation.top_down import top_down_rgb
from mass_rl.mapping import SemanticVoxelMap

__all__ = ["MapVideo", "VideoAgent", "ground_truth_window"]

PHASES = ("walkthrough", "unshuffle")
WINDOW_MARGIN = 0.5  # metres of map shown around the room


def ground_truth_window(task, *, margin: float = WINDOW_MARGIN) -> tuple[float, ...]:
    """The room's extent in the agent's start frame, for a map panel that never moves.

    Ground truth (the room's walls): for the evaluation's videos only.

    Args:
        task: the episode's task.
        margin: keyword-only; metres added on each side.

    Returns:
        ``(x_min, x_max, y_min, y_max)`` metres of the map's frame.

    Examples:
        >>> from envs import split_tasks
        >>> x0, x1, y0, y1 = ground_truth_window(split_tasks("val")[0].make())
        >>> x0 < 0 < x1 and y0 < 0 < y1  # the agent starts inside the room
        True
    """
    scene = task.scene
    corners = [(x, y, 0.0) for x in (0.0, scene.width) for y in (0.0, scene.depth)]
    xy = to_agent_frame(task, np.array(corners))[:, :2]
    low, high = xy.min(0) - margin, xy.max(0) + margin
    return float(low[0]), float(high[0]), float(low[1]), float(high[1])


class MapVideo:
    """An MP4 of an episode, a frame per step: RGB and depth beside the map so far.

    Args:
        path: the ``.mp4`` to write (its folder is created).
        window: keyword-only; ``(x_min, x_max, y_min, y_max)`` metres of the
            map's frame the map panel shows (e.g. :func:`ground_truth_window`).
        fps: keyword-only; frames per second.
    """

    def __init__(self, path: str | Path, *, window: Sequence[float], fps: float = FPS):
        self.window = tuple(float(v) for v in window)
        self._video = VideoWriter(path, fps=fps)

    def add(self, obs: Mapping, vmap: SemanticVoxelMap | None, *, header: str) -> None:
        """Draw one frame: ``obs``'s views beside ``vmap`` (``None``: views only).

        Args:
            obs: an observation with ``rgb``, ``depth`` and ``pose`` (numpy
                arrays or tensors).
            vmap: the map to show, in the frame of ``obs["pose"]``.
            header: keyword-only; the text of the bar on top.
        """
        rgb, depth = np.asarray(obs["rgb"]), np.asarray(obs["depth"])
        views = tile(
            [titled(rgb, "RGB"), titled(depth_rgb(depth), "depth (black: no hit)")],
            vertical=True,
        )
        panels = [views]
        if vmap is not None:
            pose = np.asarray(obs["pose"], dtype=float).reshape(-1)
            panels.append(_map_panel(vmap, self.window, pose, rows=views.shape[0] - TITLE_PX))
        self._video.write(titled(tile(panels), header))

    def close(self) -> Path:
        """Finish the file; returns its path."""
        return self._video.close()


def _map_panel(vmap: SemanticVoxelMap, window: tuple, pose: np.ndarray, *, rows: int) -> np.ndarray:
    """The map inside ``window``, ``rows`` tall, with the agent at ``pose`` (map frame)."""
    image, (x0, x1, y0, y1), _ = top_down_rgb(vmap, window=window)
    panel = fit_height((image * 255).astype(np.uint8), rows)
    height, width = panel.shape[:2]
    per_metre = height / (y1 - y0)
    x, y, yaw = pose[0], pose[1], pose[3]
    centre = ((x - x0) / (x1 - x0) * width, (y1 - y) * per_metre)
    draw_agent(panel, centre, yaw, radius=max(2, round(AGENT_RADIUS * per_metre)))
    return titled(panel, "map (yellow: seen floor, grey: unseen)")


class VideoAgent:
    """An agent that films its episode: a :class:`MapVideo` frame per action.

    It forwards the runner's protocol (``reset``, ``act``) and every other
    attribute (``maps``, ``episode_record``, ...) to the wrapped agent, so the
    evaluation treats it as that agent. The map panel shows the current
    phase's map when the agent has ``maps`` (``MassAgent``).

    Args:
        agent: the agent to film.
        path: the ``.mp4`` to write.
        window: keyword-only; the map panel's extent (:func:`ground_truth_window`).
        fps: keyword-only; frames per second.
    """

    def __init__(self, agent: Any, path: str | Path, *, window: Sequence[float], fps: float = FPS):
        self.agent = agent
        self.video = MapVideo(path, window=window, fps=fps)
        self._steps = [0, 0]

    def reset(self, obs: Mapping) -> None:
        """Start the wrapped agent's episode."""
        self._steps = [0, 0]
        self.agent.reset(obs)

    def act(self, obs: Mapping) -> Any:
        """The wrapped agent's action for ``obs``; the frame shows ``obs`` and the map after it."""
        action = self.agent.act(obs)
        phase = int(np.asarray(obs["phase"]).reshape(()))
        maps = getattr(self.agent, "maps", None)
        name = action if isinstance(action, str) else ACTIONS[int(action)]
        header = f"{PHASES[phase]} step {self._steps[phase]}: next {name}"
        self.video.add(obs, None if maps is None else maps[phase], header=header)
        self._steps[phase] += 1
        return action

    def close(self) -> Path:
        """Finish the video; returns its path."""
        return self.video.close()

    def __getattr__(self, name: str) -> Any:
        if name == "agent":  # not set yet (a copy being built): no recursion
            raise AttributeError(name)
        return getattr(self.agent, name)
