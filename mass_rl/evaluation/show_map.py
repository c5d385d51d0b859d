"""Look at a walkthrough map: the top-down semantic voxel map beside the room's true plan.

A Hydra app (``configs/show_map.yaml``: the options of ``python -m envs.show``;
``--help`` lists them)::

    python -m mass_rl.evaluation.show_map split=val scene=0 episode=0 out=DIR
    python -m mass_rl.evaluation.show_map scene=bedroom/2 video=true out=DIR

It runs one walkthrough of the task in :class:`envs.RearrangeEnv` with
:class:`~mass_rl.transforms.SemanticMapTransform` fed by ground-truth
segmentation, and writes ``walkthrough_map.png``: on the left the room's
plan (furniture, objects at their goals, the agent's start), on the right the
map's top-down view, one cell per voxel column, coloured by its most likely
class, the free floor it saw in pale yellow and what it never saw in dark grey,
drawn in the same world frame (the map lives in the start-relative frame; the
figure rotates it back using the start pose). The walkthrough is an oracle
coverage route: it visits viewpoints spread over the reachable floor (ground
truth) and looks around at each, within RoomR's 250 steps. With
``video=true`` it also writes ``walkthrough_map.mp4``: a frame per step, the
RGB and depth beside the map as it grows (:mod:`mass_rl.evaluation.video`).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch
from matplotlib.patches import Rectangle
from matplotlib.transforms import Affine2D
from omegaconf import DictConfig
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv

from envs import ACTIONS, RearrangeEnv, TaskKey
from envs.cli import run_app
from envs.expert import plan_actions
from envs.show import draw_plan, episode_options, new_figure, plan_handles, side_legend
from envs.sim.world import AgentPose
from envs.tasks import scene_seeds
from mass_rl.evaluation.ground_truth import start_frame
from mass_rl.evaluation.top_down import draw_top_down, map_legend
from mass_rl.evaluation.video import MapVideo, ground_truth_window
from mass_rl.mapping import SemanticVoxelMap
from mass_rl.transforms import ground_truth_map_transform

__all__ = [
    "FILE",
    "VIDEO_FILE",
    "main",
    "oracle_coverage_walkthrough",
    "render_oracle_walkthrough_map",
]

FILE = "walkthrough_map.png"
VIDEO_FILE = "walkthrough_map.mp4"
LOOK_DOWN = 2  # pitch index: 30 degrees down, where most objects are in view


def oracle_coverage_walkthrough(
    env,
    td: TensorDictBase,
    *,
    viewpoints: int = 8,
    on_step: Callable[[TensorDictBase, str], None] | None = None,
) -> int:
    """Walk the env's walkthrough along an oracle coverage route, then end it with ``done``.

    The route visits ``viewpoints`` reachable cells chosen by farthest-point
    sampling from the start (ground-truth free grid) and turns a full circle
    at each, looking 30 degrees down; it stops one step before the budget.

    Args:
        env: a :class:`envs.RearrangeEnv`, possibly inside a ``TransformedEnv``.
        td: the tensordict its ``reset()`` returned.
        viewpoints: keyword-only; how many cells to visit.
        on_step: keyword-only; called as ``on_step(td, action_name)`` after
            every walkthrough step but the final ``done`` (whose observation is
            the unshuffle's), e.g. to record a video.

    Returns:
        The walkthrough steps taken, ``done`` included.
    """
    sim = env.sim if isinstance(env, RearrangeEnv) else env.base_env.sim
    budget, steps = sim.max_steps[0] - 1, 0
    for cell in _oracle_viewpoints(sim, viewpoints):
        goal = AgentPose(*cell, sim.agent.yaw_index, LOOK_DOWN)
        plan = plan_actions(sim.world.free, sim.agent, [goal]) or []
        for name in [*plan, "rotate_left", "rotate_left", "rotate_left"]:
            if steps >= budget:
                break
            td = _step(env, td, name)
            steps += 1
            if on_step is not None:
                on_step(td, name)
    _step(env, td, "done")
    return steps + 1


def _oracle_viewpoints(sim, n: int) -> list[tuple[int, int]]:
    start = np.array(sim.task.start_cell)
    cells = np.argwhere(sim.world.reachable(*start))
    chosen = [start]
    nearest = np.linalg.norm(cells - start, axis=1)
    while len(chosen) < min(n, len(cells)):
        chosen.append(cells[int(nearest.argmax())])
        nearest = np.minimum(nearest, np.linalg.norm(cells - chosen[-1], axis=1))
    return [tuple(int(v) for v in cell) for cell in chosen]


def _step(env, td: TensorDictBase, name: str) -> TensorDictBase:
    td = td.set("action", torch.tensor(ACTIONS.index(name)))
    return env.step_mdp(env.step(td))


def render_oracle_walkthrough_map(
    key: TaskKey, out: Path, *, width: int = 224, height: int = 224, video: bool = False
) -> list[Path]:
    """Run an oracle walkthrough of ``key``'s task and write the map-beside-plan PNG.

    Args:
        key: the task.
        out: the output folder (created).
        width: keyword-only; render width in pixels.
        height: keyword-only; render height in pixels.
        video: keyword-only; also write :data:`VIDEO_FILE`, a frame per step.

    Returns:
        The paths written: the PNG, then the video if any.
    """
    env = TransformedEnv(
        RearrangeEnv(tasks=key, width=width, height=height, privileged=True),
        ground_truth_map_transform(),
    )
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / FILE]
    try:
        td = env.reset()
        sim = env.base_env.sim
        on_step, film = None, None
        if video:
            paths.append(out / VIDEO_FILE)
            film = _WalkthroughFilm(env, td, paths[-1], ground_truth_window(sim.task))
            on_step = film.on_step
        steps = oracle_coverage_walkthrough(env, td, on_step=on_step)
        if film is not None:
            film.close()
        _ground_truth_figure(
            sim,
            env.transform.voxel_map(0, 0),
            title=f"{key.id}: walkthrough map after an oracle coverage walk of {steps} steps",
            path=paths[0],
        )
    finally:
        env.close()
    return paths


class _WalkthroughFilm:
    """The walkthrough's video: a frame at the reset, then one per step."""

    def __init__(self, env, td: TensorDictBase, path: Path, window: tuple):
        self.env, self.video, self.steps = env, MapVideo(path, window=window), 0
        self.video.add(td, env.transform.voxel_map(0, 0), header="walkthrough step 0: reset")

    def on_step(self, td: TensorDictBase, action: str) -> None:
        self.steps += 1
        header = f"walkthrough step {self.steps}: after {action}"
        self.video.add(td, self.env.transform.voxel_map(0, 0), header=header)

    def close(self) -> Path:
        return self.video.close()


def _ground_truth_figure(sim, vmap: SemanticVoxelMap, *, title: str, path: Path) -> None:
    task = sim.task
    fig = new_figure((17, 7.5))
    plan_ax, map_ax = fig.subplots(1, 2)
    draw_plan(plan_ax, task, sim.world.free, title="ground-truth plan (goal state)", legend=False)
    classes = _draw_map(map_ax, vmap, task)
    map_ax.set_xlim(plan_ax.get_xlim())
    map_ax.set_ylim(plan_ax.get_ylim())
    map_ax.set_aspect("equal")
    map_ax.set_xlabel("x (m)")
    map_ax.set_title(
        f"walkthrough map: {vmap.num_voxels} voxels, {vmap.nbytes / 1e6:.1f} MB\n"
        f"from above: most likely class per {vmap.grid.voxel_size * 100:.0f} cm column "
        "over 0.025-2.5 m",
        fontsize=9,
    )
    sections = {"plan (left, ground truth)": plan_handles(), **map_legend(classes)}
    side_legend(map_ax, sections)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100, bbox_inches="tight")


def _draw_map(ax, vmap: SemanticVoxelMap, task) -> list[int]:
    """Draw the top-down map in world metres, inside the room's walls; the classes drawn."""
    shown, classes = draw_top_down(ax, vmap)
    x, y, yaw = start_frame(task)
    shown.set_transform(Affine2D().rotate(yaw).translate(x, y) + ax.transData)
    walls = Rectangle((0, 0), task.scene.width, task.scene.depth, fill=False, lw=1.5, ec="k")
    ax.add_patch(walls)
    return classes


def _run(cfg: DictConfig) -> None:
    options = episode_options(cfg)
    room_type, seed = scene_seeds(options["split"])[options["scene"]]
    index = options["scene"] % (len(scene_seeds(options["split"])) // 4)
    key = TaskKey(options["split"], room_type, index, seed, options["episode"])
    for path in render_oracle_walkthrough_map(
        key,
        options["out"],
        width=options["width"],
        height=options["height"],
        video=options["video"],
    ):
        print(path)


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry: write the walkthrough-map PNG (and video) of one split task.

    Args:
        argv: ``key=value`` overrides of ``configs/show_map.yaml`` (those of
            ``python -m envs.show``); ``None``: the command line (Hydra:
            ``--help`` lists the options).

    Returns:
        The exit status: 0 on success, 2 on a bad option.

    Examples:
        >>> main(["split=val", "scene=0", "episode=0", "out=/tmp/map"])  # doctest: +SKIP
        0
    """
    return run_app("show_map", _run, argv)


if __name__ == "__main__":
    sys.exit(main())
