"""Look at a walkthrough map: the top-down semantic voxel map beside the room's true plan.

Run it as a module with ``key=value`` arguments (those of ``python -m envs.show``)::

    python -m mass_rl.evaluation.show_map split=val scene=0 episode=0 out=DIR

It runs one walkthrough of the task in :class:`envs.RearrangeEnv` with
:class:`~mass_rl.transforms.SemanticMapTransform` fed by ground-truth
segmentation, and writes ``walkthrough_map.png``: on the left the room's
plan (furniture, objects at their goals, the agent's start), on the right the
map's top-down view at 5 cm, each cell coloured by its most likely class and
drawn in the same world frame (the map lives in the start-relative frame; the
figure rotates it back using the start pose). The walkthrough is an oracle
coverage route: it visits viewpoints spread over the reachable floor (ground
truth) and looks around at each, within RoomR's 250 steps.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.transforms import Affine2D
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv

from envs import ACTIONS, CLASSES, RearrangeEnv, TaskKey
from envs.expert import plan_actions
from envs.show import class_colors, draw_plan, parse_args
from envs.sim.world import AgentPose
from envs.tasks import scene_seeds
from mass_rl.evaluation.ground_truth import start_frame
from mass_rl.mapping import SemanticVoxelMap
from mass_rl.transforms import ground_truth_map_transform

__all__ = [
    "FILE",
    "draw_top_down",
    "main",
    "oracle_coverage_walkthrough",
    "render_oracle_walkthrough_map",
]

FILE = "walkthrough_map.png"
CELL = 0.05  # metres per top-down cell in the figure
LOOK_DOWN = 2  # pitch index: 30 degrees down, where most objects are in view


def oracle_coverage_walkthrough(env, td: TensorDictBase, *, viewpoints: int = 8) -> int:
    """Walk the env's walkthrough along an oracle coverage route, then end it with ``done``.

    The route visits ``viewpoints`` reachable cells chosen by farthest-point
    sampling from the start (ground-truth free grid) and turns a full circle
    at each, looking 30 degrees down; it stops one step before the budget.

    Args:
        env: a :class:`envs.RearrangeEnv`, possibly inside a ``TransformedEnv``.
        td: the tensordict its ``reset()`` returned.
        viewpoints: keyword-only; how many cells to visit.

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
    key: TaskKey, out: Path, *, width: int = 224, height: int = 224
) -> Path:
    """Run an oracle walkthrough of ``key``'s task and write the map-beside-plan PNG.

    Args:
        key: the task.
        out: the output folder (created).
        width: keyword-only; render width in pixels.
        height: keyword-only; render height in pixels.

    Returns:
        The PNG's path.
    """
    env = TransformedEnv(
        RearrangeEnv(tasks=key, width=width, height=height, privileged=True),
        ground_truth_map_transform(),
    )
    try:
        steps = oracle_coverage_walkthrough(env, env.reset())
        sim, vmap = env.base_env.sim, env.transform.voxel_map(0, 0)
        out.mkdir(parents=True, exist_ok=True)
        path = out / FILE
        _ground_truth_figure(
            sim, vmap, title=f"{key.id}: oracle walkthrough, {steps} steps", path=path
        )
    finally:
        env.close()
    return path


def _ground_truth_figure(sim, vmap: SemanticVoxelMap, *, title: str, path: Path) -> None:
    task = sim.task
    fig = Figure(figsize=(16, 7.5))
    FigureCanvasAgg(fig)
    plan_ax, map_ax = fig.subplots(1, 2)
    draw_plan(plan_ax, task, sim.world.free, title="ground-truth plan", legend=False)
    classes = _draw_map(map_ax, vmap, task)
    map_ax.set_xlim(plan_ax.get_xlim())
    map_ax.set_ylim(plan_ax.get_ylim())
    map_ax.set_aspect("equal")
    map_ax.set_xlabel("x (m)")
    map_ax.set_title(
        f"walkthrough map: {vmap.num_voxels} voxels, {vmap.nbytes / 1e6:.1f} MB\n"
        "top-down max over 0.025-2.5 m, most likely class per 5 cm cell",
        fontsize=9,
    )
    colors = class_colors()
    handles = [Patch(color=colors[c], label=CLASSES[c]) for c in classes[:24]]
    map_ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100, bbox_inches="tight")


def _draw_map(ax, vmap: SemanticVoxelMap, task) -> list[int]:
    """Draw the top-down map in world metres; the classes drawn, most cells first."""
    shown, classes = draw_top_down(ax, vmap)
    x, y, yaw = start_frame(task)
    shown.set_transform(Affine2D().rotate(yaw).translate(x, y) + ax.transData)
    return classes


def draw_top_down(ax, vmap: SemanticVoxelMap) -> tuple:
    """Draw a map's most likely class per 5 cm cell, in its own (start-relative) metres.

    Args:
        ax: a matplotlib axes.
        vmap: the map (top-down max over 0.025-2.5 m).

    Returns:
        The image artist and the classes drawn, most cells first.
    """
    top = vmap.top_down(cell_size=CELL).numpy()  # (C, X, Y) in the start-relative frame
    best, mass = top.argmax(0), top.max(0)
    image = np.ones((*best.T.shape, 4))
    image[..., :3] = class_colors()[best.T]
    image[..., 3] = np.where(mass.T > 0, 1.0, 0.0)
    lower, upper = vmap.grid.lower, vmap.grid.upper
    shown = ax.imshow(
        image,
        extent=(lower[0], upper[0], lower[1], upper[1]),
        origin="lower",
        interpolation="nearest",
    )
    counts = np.bincount(best[mass > 0].ravel(), minlength=len(CLASSES))
    return shown, [int(c) for c in np.argsort(-counts) if counts[c] > 0]


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry: write the walkthrough-map PNG of one split task.

    Args:
        argv: ``key=value`` arguments (``split``, ``scene``, ``episode``,
            ``out``, ``width``, ``height``); ``sys.argv[1:]`` when ``None``.

    Returns:
        The exit status: 0 on success, 2 on bad arguments.

    Examples:
        >>> main(["split=val", "scene=0", "episode=0", "out=/tmp/map"])  # doctest: +SKIP
        0
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = parse_args(argv)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    room_type, seed = scene_seeds(args["split"])[args["scene"]]
    index = args["scene"] % (len(scene_seeds(args["split"])) // 4)
    key = TaskKey(args["split"], room_type, index, seed, args["episode"])
    print(
        render_oracle_walkthrough_map(key, args["out"], width=args["width"], height=args["height"])
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
