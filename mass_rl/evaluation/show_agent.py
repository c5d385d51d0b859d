"""A picture of one MassAgent episode: both maps, the matched instances, the disagreements.

Left: the walkthrough map; right: the unshuffle map (most likely class per
5 cm cell, in the agent's start-relative frame). Matched instances carry the
same number in both; unmatched ones a cross. On the unshuffle map an arrow
runs from each moved object's place to the place it belongs (its colour
says how the fix went); a square marks an openable found changed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from mass_rl.evaluation.show_map import draw_top_down

__all__ = ["save_agent_figure"]

# Other statuses: red. "returned": snapped back where it was found (a false disagreement).
FIX_COLORS = {"placed": "limegreen", "toggled": "limegreen", "returned": "orange"}
MARGIN = 0.75  # metres of the view beyond what the maps saw


def save_agent_figure(agent, path: Path | str, *, title: str = "") -> Path:
    """Draw a finished :class:`~mass_rl.agent.MassAgent` episode into ``path`` (PNG).

    Args:
        agent: the agent after its episode (its ``maps``, ``detection`` and
            rearrangement ``outcomes`` are read).
        path: the PNG to write (its folder is created).
        title: keyword-only; the figure's title, e.g. the episode id.

    Returns:
        The path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(15, 7))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    for ax, vmap, name in zip(axes, agent.maps, ("walkthrough", "unshuffle"), strict=True):
        draw_top_down(ax, vmap)
        ax.set_title(f"{name} map: {vmap.num_voxels} voxels", fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m, start frame)")
    _limit(axes, agent.maps)
    detection = agent.detection
    if detection is not None:
        _draw_instances(axes, detection)
        _draw_fixes(axes[1], agent)
    axes[1].legend(handles=_legend(), loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90, bbox_inches="tight")
    return path


def _limit(axes, maps) -> None:
    """Zoom both panels to what either map saw."""
    centres = np.concatenate([m.centers.numpy() for m in maps if m.num_voxels])
    if not len(centres):
        return
    low, high = centres[:, :2].min(0) - MARGIN, centres[:, :2].max(0) + MARGIN
    for ax in axes:
        ax.set_xlim(low[0], high[0])
        ax.set_ylim(low[1], high[1])


def _draw_instances(axes, detection) -> None:
    for number, match in enumerate(detection.matches, start=1):
        for ax, instance in zip(axes, (match.walkthrough, match.unshuffle), strict=True):
            x, y = instance.centroid[:2]
            ax.text(
                x,
                y,
                str(number),
                fontsize=6,
                ha="center",
                va="center",
                bbox={"boxstyle": "round,pad=0.1", "fc": "white", "alpha": 0.7},
            )
    for unmatched in detection.unmatched:
        ax = axes[0] if unmatched.phase == "walkthrough" else axes[1]
        x, y = unmatched.instance.centroid[:2]
        ax.plot(x, y, "x", color="black", ms=5, mew=1.2)


def _draw_fixes(ax, agent) -> None:
    status = {id(o.disagreement): o.status for o in agent.rearranger.outcomes}
    for d in agent.detection.disagreements:
        color = FIX_COLORS.get(status.get(id(d)), "red")
        (x0, y0), (x1, y1) = d.current[:2], d.goal[:2]
        if d.kind == "openness":
            ax.plot(x0, y0, "s", ms=12, mfc="none", mec=color, mew=2.5)
            continue
        ax.annotate(
            "",
            xy=(x1, y1),
            xytext=(x0, y0),
            arrowprops={"arrowstyle": "->", "color": color, "lw": 2.2},
        )
        ax.text(x0, y0, d.class_name, fontsize=7, color=color, ha="right", va="bottom")


def _legend() -> list:
    return [
        Line2D([], [], color="limegreen", lw=2, marker=">", label="moved: fixed (now -> goal)"),
        Line2D([], [], color="red", lw=2, marker=">", label="moved: fix failed / not reached"),
        Line2D([], [], color="orange", lw=2, marker=">", label="moved: put back (was in place)"),
        Line2D([], [], color="red", marker="s", mfc="none", ls="", label="openable changed"),
        Line2D([], [], color="black", marker="x", ls="", label="instance in one map only"),
        Line2D([], [], color="black", marker="$1$", ls="", label="matched instance number"),
    ]
