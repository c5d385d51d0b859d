"""Look at one episode: both phases' start views and a top-down plan, as PNGs.

Run it as a module with ``key=value`` arguments::

    python -m envs.show split=val scene=0 episode=3 out=show_val_0_3

``scene`` indexes the split's scene list (:func:`envs.tasks.scene_seeds`, room
types in order), ``episode`` is RoomR's episode index (0..49). Optional
``width`` and ``height`` set the render resolution (default 224x224). It writes

- ``walkthrough_start.png``: RGB, depth and semantic segmentation after ``reset``;
- ``unshuffle_start.png``: the same three panels after stepping ``done`` once;
- ``plan.png``: a top-down plan with furniture, every pickupable's goal, the
  agent's start and an arrow per changed object from its shuffled position to
  its goal.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, FancyArrowPatch, Patch, Rectangle

from envs.classes import CLASS_INDEX, CLASS_KIND, CLASSES
from envs.scenes.layout import AGENT_RADIUS, GRID_STEP, ROOM_TYPES
from envs.sim.core import RearrangeSim
from envs.tasks import EPISODES_PER_SCENE, SPLITS, Task, make_task, scene_seeds

__all__ = ["class_colors", "draw_plan", "main", "parse_args", "render_episode_pngs"]

FILES = ("walkthrough_start.png", "unshuffle_start.png", "plan.png")
MAX_LEGEND = 18
FREE_FLOOR = (1.0, 0.96, 0.80, 1.0)  # RGBA of navigable cells in the plan
_KEYS = ("split", "scene", "episode", "out", "width", "height")
_USAGE = (
    "usage: python -m envs.show split=val scene=0 episode=3 out=DIR [width=224] [height=224]\n"
    f"  split    one of {', '.join(SPLITS)} (default val)\n"
    "  scene    index into the split's scene list, scene_seeds(split) order, or a\n"
    '           record\'s room_type/index (scene: "bedroom/2" in episodes.jsonl)\n'
    "           (0..19 for val/test, 0..79 for train; default 0)\n"
    f"  episode  RoomR episode index, 0..{EPISODES_PER_SCENE - 1} (default 0)\n"
    "  out      output folder (default show/<split>-<scene>-<episode>)\n"
    "  width    render width in pixels, 16..1024 (default 224)\n"
    "  height   render height in pixels, 16..1024 (default 224)"
)


def class_colors() -> np.ndarray:
    """One RGB colour per entry of :data:`envs.CLASSES`, for segmentation images.

    Structure is grey; furniture takes the soft ``tab20c``/``Pastel1`` shades,
    openables the dark ``Dark2`` ones and the 40 pickupable types the 40
    distinct colours of ``tab20`` and ``tab20b``, so every class of one kind
    has its own colour.

    Returns:
        A ``(len(CLASSES), 3)`` float array in ``[0, 1]``.

    Examples:
        >>> colors = class_colors()
        >>> colors.shape == (len(CLASSES), 3)
        True
    """

    def table(name: str) -> list:
        return [tuple(c[:3]) for c in matplotlib.colormaps[name].colors]

    tab20 = table("tab20")
    palettes = {
        "furniture": table("tab20c")[:16] + table("Pastel1"),
        "openable": table("Dark2"),
        "pickupable": tab20[0::2] + tab20[1::2] + table("tab20b"),
    }
    used = dict.fromkeys(palettes, 0)
    colors = np.zeros((len(CLASSES), 3))
    for k, name in enumerate(CLASSES):
        kind = CLASS_KIND[name]
        if kind == "structure":
            colors[k] = (0.45, 0.45, 0.45)
            continue
        palette = palettes[kind]
        colors[k] = palette[used[kind] % len(palette)]
        used[kind] += 1
    return colors


def render_episode_pngs(
    task: Task, out_dir: str | Path, *, width: int = 224, height: int = 224
) -> list[Path]:
    """Render a task's two phase-start views and its top-down plan to PNG files.

    Args:
        task: the episode to show (``make_task(...)`` or ``TaskKey.make()``).
        out_dir: the folder to write into; created if missing.
        width: render width in pixels.
        height: render height in pixels.

    Returns:
        The paths written: ``walkthrough_start.png``, ``unshuffle_start.png``
        and ``plan.png``, in that order.

    Examples:
        >>> from envs.tasks import make_task
        >>> task = make_task("bathroom", 20, 1)
        >>> paths = render_episode_pngs(task, "/tmp/show", width=64, height=64)
        >>> [p.name for p in paths]
        ['walkthrough_start.png', 'unshuffle_start.png', 'plan.png']
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sim = RearrangeSim(width=width, height=height, privileged=True)
    try:
        first = sim.reset(task)
        free = sim.world.free.copy()
        second, _, _, info = sim.step("done")
        if not info["phase_done"]:
            raise RuntimeError("stepping 'done' did not end the walkthrough")
    finally:
        sim.close()
    title = _task_title(task)
    paths = [out / name for name in FILES]
    _phase_figure(first, f"walkthrough start (goal state) - {title}", paths[0])
    _phase_figure(second, f"unshuffle start (shuffled state) - {title}", paths[1])
    _plan_figure(task, free, f"plan - {title}", paths[2])
    return paths


def _task_title(task: Task) -> str:
    changed = ", ".join(task.changed) or "nothing"
    return (
        f"{task.room_type} seed {task.scene_seed} episode {task.episode_index} (changed: {changed})"
    )


def _figure(size: tuple[float, float]) -> Figure:
    """A figure drawn by the Agg canvas, outside pyplot (no global backend change)."""
    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    return fig


# -- phase views -------------------------------------------------------------------------------
def _phase_figure(obs: dict, title: str, path: Path) -> None:
    rgb, depth = obs["rgb"], obs["depth"]
    semantic = obs["privileged"]["semantic"]
    fig = _figure((15.5, 4.6))
    axes = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1, 1.2, 1]})
    axes[0].imshow(rgb, interpolation="nearest")
    axes[0].set_title("RGB")

    masked = np.ma.masked_where(depth <= 0, depth)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="black")
    vmax = float(depth.max()) if depth.max() > 0 else 1.0
    image = axes[1].imshow(masked, cmap=cmap, vmin=0.0, vmax=vmax, interpolation="nearest")
    fig.colorbar(
        image, ax=axes[1], fraction=0.046, pad=0.03, label="planar depth (m); black: no hit"
    )
    axes[1].set_title("depth")

    colors = class_colors()
    axes[2].imshow(colors[semantic], interpolation="nearest")
    axes[2].set_title("semantic (ground truth)")
    present, counts = np.unique(semantic, return_counts=True)
    order = sorted(zip(present.tolist(), counts.tolist(), strict=True), key=lambda t: -t[1])
    handles = [Patch(facecolor=colors[k], edgecolor="k", label=CLASSES[k]) for k, _ in order]
    if len(handles) > MAX_LEGEND:
        rest = len(handles) - MAX_LEGEND + 1
        handles = handles[: MAX_LEGEND - 1] + [Patch(facecolor="w", label=f"+{rest} more")]
    axes[2].legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7, frameon=False
    )
    pose = obs["pose"]
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(f"{title}\npose (relative): {np.array2string(pose, precision=2)}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100, bbox_inches="tight")


# -- plan --------------------------------------------------------------------------------------
def _plan_figure(task: Task, free: np.ndarray, title: str, path: Path) -> None:
    size, aspect = 8.0, task.scene.depth / task.scene.width
    fig = _figure((size + 3.0, max(size * aspect, 4.0) + 1.0))
    draw_plan(fig.subplots(), task, free, title=title)
    fig.tight_layout()
    fig.savefig(path, dpi=100, bbox_inches="tight")


def draw_plan(ax, task: Task, free: np.ndarray, *, title: str = "", legend: bool = True) -> None:
    """Draw ``task``'s ground-truth plan on a matplotlib axes, in world metres.

    Args:
        ax: the axes.
        task: the task (its scene, goal and shuffled layouts).
        free: the navigable cells (``World.free``), drawn as the floor.
        title: keyword-only; the first title line (the room size follows).
        legend: keyword-only; add the legend to the right of the axes.
    """
    scene = task.scene
    colors = class_colors()
    floor = np.zeros((*free.T.shape, 4))
    floor[free.T] = FREE_FLOOR
    ax.imshow(
        floor,
        extent=(0, free.shape[0] * GRID_STEP, 0, free.shape[1] * GRID_STEP),
        origin="lower",
        interpolation="nearest",
        zorder=0,
    )
    ax.add_patch(Rectangle((0, 0), scene.width, scene.depth, fill=False, lw=2.5, ec="k", zorder=1))

    opened = set(task.opened)
    for f in sorted(scene.furniture, key=lambda f: f.z):
        x0, y0, x1, y1 = f.footprint()
        changed = f.name in opened
        ax.add_patch(
            Rectangle(
                (x0, y0),
                x1 - x0,
                y1 - y0,
                facecolor=(*colors[CLASS_INDEX[f.object_type]], 0.55),
                edgecolor="red" if changed else "0.2",
                lw=2.5 if changed else 0.8,
                hatch="///" if f.openable else None,
                zorder=2 + (f.z > 0),
            )
        )
        label = f.name
        if changed:
            goal, start = task.goal_openness[f.name], task.start_openness[f.name]
            label += f"\nopenness {goal:.2f}->{start:.2f}"
        ax.text(
            (x0 + x1) / 2,
            (y0 + y1) / 2 - (0.12 if f.z > 0 else 0.0),
            label,
            ha="center",
            va="center",
            fontsize=6.5,
            color="darkred" if changed else "k",
            zorder=6,
            bbox={"boxstyle": "round,pad=0.15", "fc": "w", "ec": "none", "alpha": 0.6},
        )

    moved = set(task.moved)
    for spec, goal in zip(scene.objects, task.goal_placements, strict=True):
        x, y, _ = goal.position
        edge = "red" if spec.name in moved else "k"
        ax.plot(
            x, y, "o", ms=6, mfc=colors[CLASS_INDEX[spec.object_type]], mec=edge, mew=1.2, zorder=7
        )

    for spec, start, goal in zip(
        scene.objects, task.start_placements, task.goal_placements, strict=True
    ):
        if spec.name not in moved:
            continue
        (sx, sy, sz), (gx, gy, gz) = start.position, goal.position
        ax.plot(sx, sy, "X", ms=9, mfc="red", mec="k", zorder=8)
        if math.hypot(gx - sx, gy - sy) > 0.03:
            ax.add_patch(
                FancyArrowPatch(
                    (sx, sy),
                    (gx, gy),
                    arrowstyle="-|>",
                    mutation_scale=16,
                    lw=1.8,
                    color="red",
                    shrinkA=4,
                    shrinkB=4,
                    zorder=8,
                )
            )
        right, up = gx >= sx, gy >= sy  # label on the side the arrow leaves from
        ax.annotate(
            f"{spec.name}\n{start.support} (z {sz:.2f}) -> {goal.support} (z {gz:.2f})",
            (sx, sy),
            xytext=(-6 if right else 6, -6 if up else 6),
            textcoords="offset points",
            ha="right" if right else "left",
            va="top" if up else "bottom",
            fontsize=7,
            color="darkred",
            zorder=12,
            bbox={"boxstyle": "round,pad=0.2", "fc": "w", "ec": "red", "alpha": 0.85},
        )

    (i, j), yaw = task.start_cell, task.start_yaw_index * math.pi / 2
    cx, cy = (i + 0.5) * GRID_STEP, (j + 0.5) * GRID_STEP
    ax.add_patch(Circle((cx, cy), AGENT_RADIUS, fc="royalblue", ec="k", alpha=0.6, zorder=10))
    ax.add_patch(
        FancyArrowPatch(
            (cx, cy),
            (cx + 0.45 * math.cos(yaw), cy + 0.45 * math.sin(yaw)),
            arrowstyle="-|>",
            mutation_scale=18,
            lw=2.2,
            color="navy",
            zorder=11,
        )
    )

    handles = [
        Patch(facecolor="0.8", edgecolor="0.2", label="furniture footprint"),
        Patch(facecolor="0.8", edgecolor="0.2", hatch="///", label="openable"),
        Patch(facecolor="0.8", edgecolor="red", lw=2.5, label="changed openable (goal->start)"),
        Patch(facecolor=FREE_FLOOR, label="free floor (goal state)"),
        Line2D([], [], marker="o", ls="", mfc="0.7", mec="k", label="pickupable at goal"),
        Line2D(
            [], [], marker="X", ls="", mfc="red", mec="k", ms=9, label="moved: shuffled position"
        ),
        Line2D([], [], color="red", lw=1.8, marker=">", label="moved: shuffled -> goal"),
        Line2D([], [], marker="o", ls="", mfc="royalblue", mec="k", ms=10, label="agent start"),
    ]
    if legend:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    ax.set_xlim(-0.2, scene.width + 0.2)
    ax.set_ylim(-0.2, scene.depth + 0.2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{title}\nroom {scene.width:.2f} x {scene.depth:.2f} m", fontsize=9)


# -- command line ------------------------------------------------------------------------------
def parse_args(argv: Sequence[str]) -> dict:
    """Parse ``key=value`` arguments of ``python -m envs.show``.

    Args:
        argv: the arguments, without the program name.

    Returns:
        A dict with ``split`` (str), ``scene``, ``episode``, ``width``,
        ``height`` (int) and ``out`` (:class:`~pathlib.Path`).

    Raises:
        ValueError: on a malformed argument, an unknown key or a bad value;
            the message says what is valid.

    Examples:
        >>> args = parse_args(["split=val", "scene=2", "episode=3"])
        >>> args["split"], args["scene"], args["episode"], args["width"]
        ('val', 2, 3, 224)
        >>> parse_args(["scene=bedroom/2"])["scene"]  # a record's scene
        12
    """
    raw: dict[str, str] = {}
    for arg in argv:
        key, sep, value = arg.partition("=")
        if not sep or not key:
            raise ValueError(f"arguments are key=value, got {arg!r}")
        if key not in _KEYS:
            raise ValueError(f"unknown key {key!r}; valid keys: {', '.join(_KEYS)}")
        if key in raw:
            raise ValueError(f"key {key!r} given twice")
        raw[key] = value
    split = raw.get("split", "val")
    if split not in SPLITS:
        raise ValueError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
    n_scenes = len(scene_seeds(split))
    args = {
        "split": split,
        "scene": _scene_arg(raw, split, n_scenes),
        "episode": _int_arg(raw, "episode", 0, 0, EPISODES_PER_SCENE - 1, ""),
        "width": _int_arg(raw, "width", 224, 16, 1024, ""),
        "height": _int_arg(raw, "height", 224, 16, 1024, ""),
    }
    default_out = f"show/{split}-{args['scene']}-{args['episode']}"
    out = raw.get("out", default_out)
    if not out:
        raise ValueError("out must be a folder path, got ''")
    args["out"] = Path(out)
    return args


def _scene_arg(raw: dict[str, str], split: str, n_scenes: int) -> int:
    """The scene's index in ``scene_seeds(split)``, from an index or a record's ``room/index``."""
    room, sep, index = raw.get("scene", "").partition("/")
    if not sep:
        return _int_arg(raw, "scene", 0, 0, n_scenes - 1, f" ({split} has {n_scenes} scenes)")
    per_room = n_scenes // len(ROOM_TYPES)
    if room not in ROOM_TYPES or not index.isdigit() or int(index) >= per_room:
        rooms = ", ".join(ROOM_TYPES)
        raise ValueError(
            f"scene must be an index or a record's room_type/index (rooms: {rooms}; "
            f"index 0..{per_room - 1}), got {raw['scene']!r}"
        )
    return ROOM_TYPES.index(room) * per_room + int(index)


def _int_arg(raw: dict[str, str], key: str, default: int, low: int, high: int, note: str) -> int:
    if key not in raw:
        return default
    try:
        value = int(raw[key])
    except ValueError:
        raise ValueError(f"{key} must be an integer in {low}..{high}, got {raw[key]!r}") from None
    if not low <= value <= high:
        raise ValueError(f"{key} must be in {low}..{high}{note}, got {value}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry: render the PNGs of one split task and print their paths.

    Args:
        argv: ``key=value`` arguments; ``sys.argv[1:]`` when ``None``.

    Returns:
        The exit status: 0 on success, 2 on bad arguments.

    Examples:
        >>> main(["split=val", "scene=0", "episode=3", "out=/tmp/show", "width=64", "height=64"])
        ... # doctest: +SKIP
        0
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    if any(a in ("-h", "--help", "help") for a in argv):
        print(_USAGE)
        return 0
    try:
        args = parse_args(argv)
    except ValueError as error:
        print(f"error: {error}\n{_USAGE}", file=sys.stderr)
        return 2
    room_type, seed = scene_seeds(args["split"])[args["scene"]]
    task = make_task(room_type, seed, args["episode"])
    print(
        f"{args['split']} scene {args['scene']} = {room_type} seed {seed}, "
        f"episode {args['episode']}: moved {list(task.moved)}, opened {list(task.opened)}"
    )
    for path in render_episode_pngs(task, args["out"], width=args["width"], height=args["height"]):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
