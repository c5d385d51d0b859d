"""A picture of one MassAgent episode: both maps, the matched instances, the disagreements.

Left: the walkthrough map; right: the unshuffle map (most likely class per
voxel column, seen floor, never seen; in the agent's start-relative frame).
Matched instances carry the same number in both; unmatched ones a cross. On
the unshuffle map a solid arrow runs from each object the agent found moved to
the place it belongs, and a square marks each openable it found changed; their
colour says how the fix went. The true changes (which
:func:`save_ground_truth_figure` reads from the task) are drawn beside them in
violet: a dashed arrow per object the shuffle moved (from where it was put to
its goal, which the walkthrough map marks with a star) and a diamond per
openable it changed, so what the agent missed is a violet mark with no arrow or
square of its own. The title carries the episode's metrics.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.lines import Line2D

from envs.show import new_figure, side_legend
from mass_rl.evaluation.ground_truth import ground_truth_changes, ground_truth_openables
from mass_rl.evaluation.top_down import draw_top_down, map_legend
from mass_rl.evaluation.video import ground_truth_window
from mass_rl.rearrange import GroundTruthChange, GroundTruthOpenable

__all__ = ["FIX_COLORS", "TRUE_CHANGE_COLOR", "save_agent_figure", "save_ground_truth_figure"]

#: ``(moved, opened)``: what the shuffle changed, in the agent's frame.
TrueChanges = tuple[Sequence[GroundTruthChange], Sequence[GroundTruthOpenable]]

# A fix's outcome -> its colour; every other outcome (failed, not tried): FAILED_COLOR.
# "returned": snapped back where it was found (a false disagreement).
FIX_COLORS = {"placed": "limegreen", "toggled": "limegreen", "returned": "orange"}
FAILED_COLOR = "red"
TRUE_CHANGE_COLOR = "darkviolet"
MARGIN = 0.75  # metres of the view beyond what the maps saw, without a task
PHASES = ("walkthrough", "unshuffle")


def save_agent_figure(
    agent,
    path: Path | str,
    *,
    record: Mapping[str, Any] | None = None,
    true_changes: TrueChanges | None = None,
    window: Sequence[float] | None = None,
    title: str = "",
) -> Path:
    """Draw a finished :class:`~mass_rl.agent.MassAgent` episode into ``path`` (PNG).

    Args:
        agent: the agent after its episode (its ``maps``, ``detection`` and
            rearrangement ``outcomes`` are read).
        path: the PNG to write (its folder is created).
        record: keyword-only; the episode's record (``episodes.jsonl``): its
            id and agent config head the title, its metrics follow.
        true_changes: keyword-only; ``(moved, opened)``, what the shuffle
            changed in the agent's frame, drawn beside the agent's findings.
        window: keyword-only; ``(x_min, x_max, y_min, y_max)`` metres to show
            (default: what either map saw).
        title: keyword-only; the title's first line (default: the record's id).

    Returns:
        The path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = new_figure((17, 7.5))
    axes = fig.subplots(1, 2)
    rank: dict[int, int] = {}  # both maps' classes: a class's best rank in either
    for ax, vmap, phase in zip(axes, agent.maps, PHASES, strict=True):
        _, classes = draw_top_down(ax, vmap)
        for k, c in enumerate(classes):
            rank[c] = min(k, rank.get(c, k))
        ax.set_title(f"{phase} map: {vmap.num_voxels} voxels", fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m, start frame)")
    axes[0].set_ylabel("y (m, start frame)")
    _limit(axes, agent.maps, window)
    if agent.detection is not None:
        _draw_instances(axes, agent.detection)
        _draw_fixes(axes[1], agent)
    sections = {"the agent's findings": _findings_handles()}
    if true_changes is not None:
        _draw_true_changes(axes, *true_changes)
        sections["the true changes (the task)"] = _true_change_handles()
    side_legend(axes[1], {**sections, **map_legend(sorted(rank, key=rank.get), limit=20)})
    fig.suptitle(_title(title, record), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90, bbox_inches="tight")
    return path


def save_ground_truth_figure(
    agent, path: Path | str, *, task, record: Mapping[str, Any] | None = None
) -> Path:
    """:func:`save_agent_figure` with ``task``'s true changes, over the room.

    Ground truth: the evaluation's picture (``evaluate.py figures=true``), drawn
    after the episode; the agent never sees it.

    Args:
        agent: the agent after its episode.
        path: the PNG to write.
        task: keyword-only; the episode's task.
        record: keyword-only; the episode's record.

    Returns:
        The path.
    """
    changes = (ground_truth_changes(task), ground_truth_openables(task))
    window = ground_truth_window(task)
    return save_agent_figure(agent, path, record=record, true_changes=changes, window=window)


def _title(first: str, record: Mapping[str, Any] | None) -> str:
    """The title: the episode and agent, then its metrics, when there is a record."""
    if record is None:
        return first
    agent = record.get("agent", {})
    parts = [f"{key}={value['name']}" for key, value in agent.items() if isinstance(value, dict)]
    head = f"{first or record['id']}: agent={agent.get('name', '?')} {' '.join(parts)}".rstrip()
    return "\n".join([head, *_metric_lines(record)])


def _metric_lines(record: Mapping[str, Any]) -> list[str]:
    """The record's headline metrics, two lines; fields it lacks are left out."""

    def show(key: str, label: str | None = None, digits: int = 2) -> str | None:
        if key not in record:
            return None
        value = record[key]
        text = "n/a" if value is None else f"{value:.{digits}f}"
        return f"{label or key} {text}"

    scores = [
        show("success", digits=0),
        show("prop_fixed_strict"),
        show("prop_fixed"),
        show("energy_prop"),
        show("num_fixed", "fixed", 0),
        show("num_initially_misplaced", "of misplaced", 0),
        show("num_newly_misplaced", "newly misplaced", 0),
    ]
    found = [
        show("disagreements", digits=0),
        show("disagreement_precision", "precision"),
        show("disagreement_recall", "recall"),
        show("steps_walkthrough", "steps: walkthrough", 0),
        show("steps_unshuffle", "unshuffle", 0),
    ]
    failures = [k.removeprefix("failure_") for k, v in record.items() if k.startswith("failure_")]
    failed = [k for k in failures if record[f"failure_{k}"]]
    found.append(f"failures: {', '.join(failed) or 'none'}" if failures else None)
    return [", ".join(p for p in line if p) for line in (scores, found)]


def _limit(axes, maps, window) -> None:
    """Zoom both panels to ``window`` (the room), else to what either map saw."""
    if window is None:
        seen = [m.centers.numpy() for m in maps if m.num_voxels]
        if not seen:
            return
        centres = np.concatenate(seen)
        low, high = centres[:, :2].min(0) - MARGIN, centres[:, :2].max(0) + MARGIN
        window = (low[0], high[0], low[1], high[1])
    for ax in axes:
        ax.set_xlim(window[0], window[1])
        ax.set_ylim(window[2], window[3])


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
        color = FIX_COLORS.get(status.get(id(d)), FAILED_COLOR)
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
        _label(ax, (x0, y0), d.class_name, color, ha="right", va="bottom")


def _draw_true_changes(
    axes, moved: Sequence[GroundTruthChange], opened: Sequence[GroundTruthOpenable]
) -> None:
    """The true changes, in the agent's frame: goals (left), moves and openables (both)."""
    for change in moved:
        (gx, gy, _), (cx, cy, _) = change.goal_position, change.current_position
        axes[0].plot(gx, gy, "*", ms=11, mfc="none", mec=TRUE_CHANGE_COLOR, mew=1.5)
        _label(axes[0], (gx, gy), change.object_type, TRUE_CHANGE_COLOR, ha="left", va="top")
        axes[1].annotate(
            "",
            xy=(gx, gy),
            xytext=(cx, cy),
            arrowprops={
                "arrowstyle": "->",
                "color": TRUE_CHANGE_COLOR,
                "lw": 1.5,
                "linestyle": "--",
                "shrinkA": 0,
                "shrinkB": 0,
            },
        )
        axes[1].plot(cx, cy, "o", ms=5, color=TRUE_CHANGE_COLOR)
        _label(axes[1], (cx, cy), change.object_type, TRUE_CHANGE_COLOR, ha="left", va="top")
    for openable in opened:
        x, y, _ = openable.position
        for ax in axes:
            ax.plot(x, y, "D", ms=15, mfc="none", mec=TRUE_CHANGE_COLOR, mew=1.5, ls="")
        _label(axes[1], (x, y), openable.name, TRUE_CHANGE_COLOR, ha="left", va="top")


def _label(ax, xy: tuple[float, float], text: str, color: str, *, ha: str, va: str) -> None:
    """A class name by a mark, on a pale box: readable on any map colour.

    The agent's labels sit above-left of their mark, the ground truth's below-right.
    """
    box = {"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.75}
    ax.text(*xy, text, fontsize=7, color=color, ha=ha, va=va, bbox=box, zorder=5)


def _findings_handles() -> list:
    """Legend entries of the agent's marks, in the colours :func:`_draw_fixes` uses."""

    def arrow(color: str, label: str) -> Line2D:
        return Line2D([], [], color=color, lw=2, marker=">", label=label)

    def square(color: str, label: str) -> Line2D:
        return Line2D([], [], color=color, marker="s", mfc="none", mew=2, ls="", label=label)

    return [
        arrow(FIX_COLORS["placed"], "found moved: put back (now -> goal)"),
        arrow(FIX_COLORS["returned"], "found moved: snapped back (it was in place)"),
        arrow(FAILED_COLOR, "found moved: fix failed / not tried"),
        square(FIX_COLORS["toggled"], "found opened/closed: toggled back"),
        square(FAILED_COLOR, "found opened/closed: toggle failed / not tried"),
        Line2D([], [], color="black", marker="x", ls="", label="instance in one map only"),
        Line2D([], [], color="black", marker="$1$", ls="", label="matched instance number"),
    ]


def _true_change_handles() -> list:
    """Legend entries of :func:`_draw_true_changes`' marks."""
    color = TRUE_CHANGE_COLOR
    return [
        Line2D([], [], color=color, lw=1.5, ls="--", marker=">", label="moved: shuffled -> goal"),
        Line2D([], [], color=color, marker="*", mfc="none", ls="", ms=10, label="moved: its goal"),
        Line2D([], [], color=color, marker="D", mfc="none", ls="", label="openable changed"),
    ]
