"""Look at one episode: both phases' start views and a top-down plan as PNGs, and a video.

A Hydra app (``configs/show.yaml``; ``--help`` lists the options)::

    python -m envs.show split=val scene=0 episode=3 out=show_val_0_3
    python -m envs.show scene=bedroom/2 episode=24 video=true  # a record's scene

``scene`` indexes the split's scene list (:func:`envs.tasks.scene_seeds`, room
types in order) or names a record's ``room_type/index``; ``episode`` is RoomR's
episode index (0..49). ``width`` and ``height`` set the render resolution
(default 224x224). It writes

- ``walkthrough_start.png``: RGB, depth and semantic segmentation after ``reset``;
- ``unshuffle_start.png``: the same three panels after stepping ``done`` once;
- ``plan.png``: a top-down plan with furniture, every pickupable's goal, the
  agent's start and an arrow per changed object from its shuffled position to
  its goal;
- with ``video=true``, ``episode.mp4``: the privileged expert
  (:class:`envs.expert.GreedyExpert`) playing the episode, a frame per step:
  its RGB, depth and ground-truth segmentation beside the plan, dimmed where
  the phase has not looked yet, with the agent and its track.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import cv2
import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, FancyArrowPatch, Patch, Rectangle
from omegaconf import DictConfig
from tqdm.auto import tqdm

from envs.classes import CLASS_INDEX, CLASS_KIND, CLASSES
from envs.cli import ConfigError, run_app
from envs.expert import GreedyExpert
from envs.scenes.layout import AGENT_RADIUS, GRID_STEP, ROOM_TYPES
from envs.sim.camera import Camera
from envs.sim.core import RearrangeSim
from envs.sim.world import AgentPose
from envs.tasks import EPISODES_PER_SCENE, SPLITS, Task, make_task, scene_seeds
from envs.video import FPS, TITLE_PX, VideoWriter, depth_rgb, draw_agent, tile, titled

__all__ = [
    "class_colors",
    "class_handles",
    "draw_plan",
    "episode_options",
    "main",
    "new_figure",
    "plan_handles",
    "render_episode_pngs",
    "render_episode_video",
    "side_legend",
]

FILES = ("walkthrough_start.png", "unshuffle_start.png", "plan.png")
VIDEO = "episode.mp4"
PHASES = ("walkthrough", "unshuffle")
MAX_LEGEND = 18
FREE_FLOOR = (1.0, 0.96, 0.80, 1.0)  # RGBA of navigable cells in the plan
UNSEEN_DIM = 0.35  # the video's plan keeps this share of brightness where nothing was seen
_SEEN_RADIUS = 0.1  # metres of plan each depth point reveals in the video
_PIXEL_STRIDE = 4  # the video back-projects every 4th pixel: enough to reveal the floor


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


def new_figure(size: tuple[float, float]) -> Figure:
    """A figure drawn by the Agg canvas, outside pyplot (no global backend change).

    Args:
        size: ``(width, height)`` in inches.

    Returns:
        The figure, ready for ``subplots`` and ``savefig``.
    """
    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    return fig


def class_handles(classes: Sequence[int], *, limit: int = MAX_LEGEND) -> list[Patch]:
    """Legend entries, one per class index in ``classes`` (in that order), in :func:`class_colors`.

    Args:
        classes: indices into :data:`envs.CLASSES`, e.g. most pixels first.
        limit: keyword-only; at most this many entries, the last one then
            saying how many classes were left out.

    Returns:
        Patches for ``legend(handles=...)``.

    Examples:
        >>> [h.get_label() for h in class_handles([0, 5, 7], limit=2)]
        ['structure', '+2 more']
    """
    colors = class_colors()
    handles = [Patch(facecolor=colors[k], edgecolor="k", lw=0.5, label=CLASSES[k]) for k in classes]
    if len(handles) > limit:
        rest = len(handles) - limit + 1
        handles = handles[: limit - 1] + [Patch(facecolor="w", label=f"+{rest} more")]
    return handles


def side_legend(
    ax,
    sections: Mapping[str, Sequence],
    *,
    fontsize: float = 7,
    anchor: tuple[float, float] = (1.02, 1.0),
) -> None:
    """One legend to the right of ``ax``: a bold heading, then its entries, per section.

    Args:
        ax: the axes.
        sections: heading -> entries (patches, lines); an empty heading adds none.
        fontsize: keyword-only; the entries' font size in points.
        anchor: keyword-only; the legend's top left corner in axes coordinates;
            ``(0, 1)`` fills an axes kept for the legend.
    """
    handles, headings = [], []
    for heading, entries in sections.items():
        if heading:
            headings.append(len(handles))
            handles.append(Patch(visible=False, label=heading))
        handles.extend(entries)
    legend = ax.legend(handles=handles, loc="upper left", bbox_to_anchor=anchor, fontsize=fontsize)
    legend.set_frame_on(False)
    for k in headings:
        legend.get_texts()[k].set_fontweight("bold")


# -- phase views -------------------------------------------------------------------------------
def _phase_figure(obs: dict, title: str, path: Path) -> None:
    rgb, depth = obs["rgb"], obs["depth"]
    semantic = obs["privileged"]["semantic"]
    fig = new_figure((15.5, 4.6))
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

    axes[2].imshow(class_colors()[semantic], interpolation="nearest")
    axes[2].set_title("semantic (ground truth)")
    present, counts = np.unique(semantic, return_counts=True)
    order = present[np.argsort(-counts, kind="stable")].tolist()
    side_legend(axes[2], {"classes, most pixels first": class_handles(order)})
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
    fig = new_figure((size + 3.0, max(size * aspect, 4.0) + 1.0))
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

    if legend:
        side_legend(ax, {"plan (ground truth)": plan_handles()}, fontsize=8)
    ax.set_xlim(-0.2, scene.width + 0.2)
    ax.set_ylim(-0.2, scene.depth + 0.2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{title}\nroom {scene.width:.2f} x {scene.depth:.2f} m", fontsize=9)


def plan_handles() -> list:
    """The legend entries of :func:`draw_plan`'s marks (fills are class colours)."""
    return [
        Patch(facecolor="0.8", edgecolor="0.2", label="furniture footprint (class colour)"),
        Patch(facecolor="0.8", edgecolor="0.2", hatch="///", label="openable"),
        Patch(facecolor="0.8", edgecolor="red", lw=2.5, label="changed openable (goal->start)"),
        Patch(facecolor=FREE_FLOOR, edgecolor="0.6", label="free floor (goal state)"),
        Patch(facecolor="white", edgecolor="0.6", label="floor too close to walls/furniture"),
        Line2D([], [], marker="o", ls="", mfc="0.7", mec="k", label="pickupable at its goal"),
        Line2D(
            [], [], marker="X", ls="", mfc="red", mec="k", ms=9, label="moved: shuffled position"
        ),
        Line2D([], [], color="red", lw=1.8, marker=">", label="moved: shuffled -> goal"),
        Line2D([], [], marker="o", ls="", mfc="royalblue", mec="k", ms=10, label="agent start"),
    ]


# -- video -------------------------------------------------------------------------------------
def render_episode_video(
    task: Task,
    path: str | Path,
    *,
    width: int = 224,
    height: int = 224,
    fps: float = FPS,
    progress: bool = True,
) -> Path:
    """Let the privileged expert play ``task`` and write a frame per step to an MP4.

    Each frame: the RGB, depth and ground-truth segmentation the agent sees,
    stacked, beside the plan (:func:`draw_plan`), dimmed where the phase has
    not looked yet (the depth of its views so far, projected onto the plan),
    with the agent and its track; a bar on top names the phase, step and action.

    Args:
        task: the episode.
        path: the ``.mp4`` to write.
        width: keyword-only; render width in pixels.
        height: keyword-only; render height in pixels.
        fps: keyword-only; frames per second.
        progress: keyword-only; show a progress bar.

    Returns:
        The path.
    """
    sim = RearrangeSim(width=width, height=height, privileged=True)
    try:
        obs = sim.reset(task)
        plan = _PlanView(task, sim.world.free, rows=3 * (height + TITLE_PX) - TITLE_PX)
        expert = GreedyExpert(sim)
        expert.reset(obs)
        budget = sum(sim.max_steps)
        with (
            VideoWriter(path, fps=fps) as video,
            tqdm(total=budget, desc="video", unit="step", disable=not progress, leave=False) as bar,
        ):
            action, done = "reset", False
            while True:
                plan.observe(sim, obs)
                phase = int(obs["phase"])
                header = f"{PHASES[phase]} step {sim.steps_per_phase[phase]}, after {action}"
                video.write(titled(_video_frame(obs, plan), header))
                if done:
                    break
                index = expert.act(obs)
                action = sim.action_names[index]
                obs, _, done, _ = sim.step(index)
                bar.update(1)
    finally:
        sim.close()
    return Path(path)


def _video_frame(obs: dict, plan: _PlanView) -> np.ndarray:
    views = [
        titled(obs["rgb"], "RGB"),
        titled(depth_rgb(obs["depth"]), "depth (black: no hit)"),
        titled(class_colors()[obs["privileged"]["semantic"]], "segmentation (ground truth)"),
    ]
    return tile([tile(views, vertical=True), plan.image()])


class _PlanView:
    """The plan as a video panel: drawn once, dimmed where unseen, with the agent's track.

    Args:
        task: the episode.
        free: the navigable cells (``World.free``).
        rows: the panel's height in pixels.
    """

    def __init__(self, task: Task, free: np.ndarray, *, rows: int):
        scene = task.scene
        fig = new_figure((scene.width + 0.4, scene.depth + 0.4))
        ax = fig.add_axes((0, 0, 1, 1))
        draw_plan(ax, task, free, legend=False)
        ax.set_axis_off()
        fig.set_dpi(rows / fig.get_size_inches()[1])
        fig.canvas.draw()
        self.background = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        self._to_display = ax.transData.transform
        self._metre = float(np.ptp(self._to_display([[0, 0], [1, 0]])[:, 0]))
        self._phase = -1

    def _pixels(self, xy: np.ndarray) -> np.ndarray:
        """World ``(N, 2)`` to integer pixel ``(column, row)`` of the panel."""
        display = self._to_display(np.asarray(xy, float).reshape(-1, 2))
        return np.stack([display[:, 0], self.background.shape[0] - display[:, 1]], 1).round()

    def observe(self, sim: RearrangeSim, obs: dict) -> None:
        """Take in a step: reveal what its depth hit, extend the track (both restart per phase)."""
        if int(obs["phase"]) != self._phase:
            self._phase = int(obs["phase"])
            self._seen = np.zeros(self.background.shape[:2], np.uint8)
            self._track: list[np.ndarray] = []
        points = self._pixels(_depth_points(obs, sim.agent)).astype(int)
        rows, cols = self._seen.shape
        inside = (points[:, 0] >= 0) & (points[:, 0] < cols) & (points[:, 1] >= 0)
        inside &= points[:, 1] < rows
        self._seen[points[inside, 1], points[inside, 0]] = 1
        self._pose = sim.agent
        self._track.append(self._pixels(self._pose.eye()[:2])[0].astype(np.int32))

    def image(self) -> np.ndarray:
        """The panel now: ``uint8`` RGB."""
        radius = max(1, round(_SEEN_RADIUS * self._metre))
        seen = cv2.dilate(self._seen, np.ones((2 * radius + 1,) * 2, np.uint8)).astype(bool)
        image = np.where(seen[..., None], self.background, self.background * UNSEEN_DIM)
        image = image.astype(np.uint8)
        track = np.array(self._track, np.int32)
        cv2.polylines(image, [track], False, (65, 105, 225), 2, cv2.LINE_AA)
        radius = max(3, round(AGENT_RADIUS * self._metre))
        draw_agent(image, track[-1], self._pose.yaw, radius=radius)
        return titled(image, "plan (ground truth), dimmed where not yet seen")


def _depth_points(obs: dict, pose: AgentPose) -> np.ndarray:
    """World ``(x, y)`` of every 4th pixel's depth hit (the camera of ``pose``)."""
    depth = obs["depth"][::_PIXEL_STRIDE, ::_PIXEL_STRIDE]
    k = obs["intrinsics"]
    rows, cols = np.nonzero(depth > 0)
    d = depth[rows, cols]
    x = (cols * _PIXEL_STRIDE - k[0, 2]) / k[0, 0]
    y = (rows * _PIXEL_STRIDE - k[1, 2]) / k[1, 1]
    right, down, forward = Camera.axes(pose.yaw, pose.pitch)
    rays = forward + x[:, None] * right + y[:, None] * down
    return (pose.eye() + d[:, None] * rays)[:, :2]


# -- command line ------------------------------------------------------------------------------
def episode_options(cfg: DictConfig) -> dict:
    """Check the episode options of ``configs/show.yaml`` (``cfg``) and resolve them.

    Args:
        cfg: the composed config (``envs.cli.compose_config("show", overrides)``).

    Returns:
        A dict with ``split`` (str), ``scene`` (the index into
        ``scene_seeds(split)``), ``episode``, ``width``, ``height`` (int),
        ``out`` (:class:`~pathlib.Path`) and ``video`` (bool).

    Raises:
        ConfigError: for a bad value; the message says what is valid.

    Examples:
        >>> from envs.cli import compose_config
        >>> options = episode_options(compose_config("show", ["scene=bedroom/2", "episode=3"]))
        >>> options["scene"], options["episode"], str(options["out"])  # bedroom 2 of val
        (12, 3, 'show/val-12-3')
    """
    if cfg.split not in SPLITS:
        raise ConfigError(f"split must be one of {', '.join(SPLITS)}, got {cfg.split!r}")
    scene = _scene_index(cfg.scene, cfg.split)
    episode = _int_option(cfg, "episode", 0, EPISODES_PER_SCENE - 1)
    if not isinstance(cfg.video, bool):
        raise ConfigError(f"video must be true or false, got {cfg.video!r}")
    if cfg.out == "":
        raise ConfigError("out must be a folder path, got ''")
    return {
        "split": cfg.split,
        "scene": scene,
        "episode": episode,
        "width": _int_option(cfg, "width", 16, 1024),
        "height": _int_option(cfg, "height", 16, 1024),
        "out": Path(cfg.out or f"show/{cfg.split}-{scene}-{episode}"),
        "video": cfg.video,
    }


def _scene_index(scene: int | str, split: str) -> int:
    """The scene's index in ``scene_seeds(split)``, from an index or a record's ``room/index``."""
    n_scenes = len(scene_seeds(split))
    per_room = n_scenes // len(ROOM_TYPES)
    if isinstance(scene, int) and not isinstance(scene, bool) and 0 <= scene < n_scenes:
        return scene
    room, _, index = str(scene).partition("/")
    if room in ROOM_TYPES and index.isdigit() and int(index) < per_room:
        return ROOM_TYPES.index(room) * per_room + int(index)
    raise ConfigError(
        f"scene must be an index 0..{n_scenes - 1} into the {split} scenes or a record's "
        f"room_type/index (room_type one of {', '.join(ROOM_TYPES)}, index "
        f"0..{per_room - 1}, e.g. scene=bedroom/2), got {scene!r}"
    )


def _int_option(cfg: DictConfig, key: str, low: int, high: int) -> int:
    value = cfg[key]
    if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
        raise ConfigError(f"{key} must be an integer in {low}..{high}, got {value!r}")
    return value


def _run(cfg: DictConfig) -> None:
    options = episode_options(cfg)
    room_type, seed = scene_seeds(options["split"])[options["scene"]]
    task = make_task(room_type, seed, options["episode"])
    print(
        f"{options['split']} scene {options['scene']} = {room_type} seed {seed}, "
        f"episode {options['episode']}: moved {list(task.moved)}, opened {list(task.opened)}"
    )
    size = {"width": options["width"], "height": options["height"]}
    for path in render_episode_pngs(task, options["out"], **size):
        print(path)
    if options["video"]:
        print(render_episode_video(task, options["out"] / VIDEO, **size))


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry: render the PNGs (and video) of one split task, print their paths.

    Args:
        argv: ``key=value`` overrides of ``configs/show.yaml``; ``None``: the
            command line (Hydra: ``--help`` lists the options).

    Returns:
        The exit status: 0 on success, 2 on a bad option.

    Examples:
        >>> main(["split=val", "scene=0", "episode=3", "out=/tmp/show", "width=64", "height=64"])
        ... # doctest: +SKIP
        0
    """
    return run_app("show", _run, argv)


if __name__ == "__main__":
    sys.exit(main())
