"""The sample-efficiency analysis: the equal-budget comparison's runs, as an experiment.

``benchmarks/budget_comparison.py`` trains each PPO baseline with the MaSS side's
simulator steps and evaluates every side on the first val episodes. This analysis
(``analysis: sample_efficiency``, an experiment without rows) reuses those runs and
evaluations, trains and evaluates nothing, and reports, on the scale's first N val
episodes of each evaluation:

- each side's simulator steps and val scores (mean ± 68% CI);
- one plot of val ``prop_fixed_strict`` against simulator steps: each baseline's
  validation points during training (``curve.jsonl``) and every side's final score;
- the fraction of each baseline's budget at which the MaSS side passes its final
  ``prop_fixed_strict`` (``budget_comparison.crossing_fraction``: an upper bound, as
  the MaSS side is measured at a few points only: the learned segmenter alone, with
  frontier search, which learns nothing, at the segmenter's training images; behaviour
  cloning on the first maps of its dataset (``bc_prefixes``); and the whole method,
  segmenter plus behaviour cloning, at its whole budget).

A side whose training run or evaluation is missing (or holds fewer than N episodes) is
named with the command that makes it. Its options (``options:``): ``runs`` (default
``outputs/comparison``, the comparison's ``--runs``), ``multiple`` (1, its
``--multiple``), ``methods`` (its baselines), ``mass_eval`` (the MaSS side's
evaluation, its ``--mass-eval``; default ``runs/eval_mass``), ``segmenter_eval``
(the segmenter-only point: ``agent=mass perception=learned search=frontier``; default
``runs/eval_mass_frontier``), ``random_eval`` (default ``runs/eval_random``) and
``bc_prefixes`` (BC's learning curve: maps -> the run directory of ``train.py
algo=bc algo.maps=MAPS``, whose ``metrics.json`` gives its ``sim_steps_total`` and
whose ``eval_val`` holds its val evaluation).
"""

from __future__ import annotations

import csv
import importlib.util
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Any

from envs.cli import CONFIGS, ConfigError
from mass_rl.evaluation.records import EpisodeStore
from mass_rl.evaluation.stats import summarize
from mass_rl.experiments.analysis import AnalysisContext, AnalysisReport

__all__ = ["SPLIT", "Side", "analyse", "budget_comparison", "comparison_sides"]

#: The comparison evaluates on val.
SPLIT = "val"
_SCORE = "prop_fixed_strict"
_MASS = "MaSS (learned segmenter + BC search)"
_SEGMENTER = "MaSS w/o semantic search (learned segmenter only)"


@cache
def budget_comparison() -> ModuleType:
    """``benchmarks/budget_comparison.py`` of this repository, as a module (not a package)."""
    path = CONFIGS.parent / "benchmarks" / "budget_comparison.py"
    spec = importlib.util.spec_from_file_location("budget_comparison", path)
    if spec is None or spec.loader is None or not path.is_file():
        raise ConfigError(f"sample_efficiency needs {path}, which is missing")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@dataclass
class Side:
    """One side of the comparison: its budget, its evaluation and what of it is missing.

    Args:
        label: its name in the table.
        steps: the simulator steps its training spent (``None``: no training).
        evaluation: its ``evaluate.py`` output_dir.
        curve: its validation points during training, ``(steps, val score)``.
        missing: what is missing and the command that makes it (``None``: nothing).
        summary: its summary of the first N episodes (``None`` while missing).
        fraction: a baseline's: the fraction of its steps at which the MaSS
            side passes its final score (``None``: it does not, or unknown).
        mass: whether it is a point of the MaSS side's curve.
    """

    label: str
    steps: int | None
    evaluation: Path
    curve: list[tuple[float, float]] = field(default_factory=list)
    missing: str | None = None
    summary: dict[str, Any] | None = None
    fraction: float | None = None
    mass: bool = False


def _first_records(directory: Path, ids: Sequence[str]) -> list[dict[str, Any]]:
    path = directory / "episodes.jsonl"
    by_id = {r["id"]: r for r in EpisodeStore(path).records()} if path.is_file() else {}
    return [by_id[i] for i in ids if i in by_id]


def _evaluate_command(overrides: Sequence[str], out: Path, episodes: int) -> str:
    words = ["python evaluate.py", *overrides, f"split={SPLIT}", f"episodes={episodes}"]
    return " ".join([*words, f"output_dir={out}"])


def _curve(path: Path) -> list[tuple[float, float]]:
    if not path.is_file():
        return []
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return [(r["sim_steps"], r[f"val_{_SCORE}"]) for r in rows if f"val_{_SCORE}" in r]


def comparison_sides(
    options: Mapping[str, Any], ids: Sequence[str], metrics: Sequence[str]
) -> list[Side]:
    """The comparison's sides, each with its summary of the episodes ``ids`` or what is missing.

    Args:
        options: the experiment's options (module docstring).
        ids: the val episode ids to report, in order.
        metrics: the metrics to summarise.

    Returns:
        MaSS, each baseline, random; each baseline with the fraction of its
        budget at which MaSS passes its final ``prop_fixed_strict`` (``None``:
        it does not, or a side is missing).

    Raises:
        ConfigError: for an unknown method or a bad ``multiple``.
    """
    comparison = budget_comparison()
    runs = Path(options.get("runs", "outputs/comparison"))
    multiple = float(options.get("multiple", 1))
    methods = list(options.get("methods", list(comparison.METHODS)))
    unknown = sorted(set(methods) - set(comparison.METHODS))
    if unknown or multiple <= 0:
        valid = ", ".join(comparison.METHODS)
        raise ConfigError(
            f"sample_efficiency: unknown methods {unknown} (valid: {valid}) "
            f"or multiple {multiple} not positive"
        )
    n = len(ids)
    tag = f"x{multiple:g}"
    budget_file = CONFIGS.parent / "checkpoints" / "search_metrics.json"
    budget = json.loads(budget_file.read_text())
    mass_eval = Path(options.get("mass_eval") or runs / "eval_mass")
    segmenter_eval = Path(options.get("segmenter_eval") or runs / "eval_mass_frontier")
    sides = [
        Side(_MASS, int(budget["sim_steps_total"]), mass_eval, mass=True),
        Side(_SEGMENTER, int(budget["segmenter_sim_steps"]), segmenter_eval, mass=True),
    ]
    overrides = {
        _MASS: comparison.FIXED_ROWS["mass"],
        _SEGMENTER: comparison.FIXED_ROWS["segmenter"],
        "random": comparison.FIXED_ROWS["random"],
    }
    for maps, directory in sorted(options.get("bc_prefixes", {}).items()):
        side = _bc_prefix_side(int(maps), Path(directory))
        overrides[side.label] = [*comparison.FIXED_ROWS["mass"],
                                 f"search.checkpoint={directory}/search.pt"]  # fmt: skip
        sides.append(side)
    train = f"python benchmarks/budget_comparison.py --multiple {multiple:g} --episodes {n}"
    for method in methods:
        run = runs / tag / method
        side = Side(method, None, runs / tag / f"eval_{method}", _curve(run / "curve.jsonl"))
        overrides[method] = [o.format(out=run) for o in comparison.METHODS[method]["eval"]]
        if (run / "metrics.json").is_file():
            side.steps = int(json.loads((run / "metrics.json").read_text())["sim_steps"])
        else:
            side.missing = (
                f"its training run `{run}/metrics.json` (`{train} --methods {method} "
                f"--runs {runs}`: trains and evaluates it)"
            )
        sides.append(side)
    sides.append(Side("random", None, Path(options.get("random_eval") or runs / "eval_random")))
    for side in sides:
        if side.missing:
            continue
        records = _first_records(side.evaluation, ids)
        if len(records) < n:
            command = _evaluate_command(overrides[side.label], side.evaluation, n)
            side.missing = (
                f"{n} val episodes in `{side.evaluation}` (it has {len(records)}): `{command}`"
            )
            continue
        side.summary = summarize(records, metrics)
    mass_curve = [
        (side.steps, side.summary["metrics"][_SCORE]["mean"])
        for side in sides
        if side.mass and side.summary is not None
    ]
    for side in sides:
        if side.mass or side.label == "random":
            continue
        theirs = side.summary["metrics"][_SCORE]["mean"] if side.summary else None
        if mass_curve and theirs is not None and side.steps:
            side.fraction = comparison.crossing_fraction(mass_curve, theirs, side.steps)
    return sides


def _bc_prefix_side(maps: int, run: Path) -> Side:
    """A point of BC's learning curve: ``train.py algo=bc algo.maps=maps`` in ``run``."""
    side = Side(f"MaSS, BC on its first {maps:,} maps", None, run / "eval_val", mass=True)
    if (run / "metrics.json").is_file():
        side.steps = int(json.loads((run / "metrics.json").read_text())["sim_steps_total"])
    else:
        side.missing = (
            f"its training run `{run}/metrics.json` (`python train.py algo=bc algo.maps={maps} "
            f"algo.val_episodes=0 output_dir={run}`; it collects its own maps unless "
            f"`{run}/dataset` links to the full run's: collection is deterministic per episode)"
        )
    return side


def analyse(context: AnalysisContext) -> AnalysisReport:
    """The comparison's table, plot and crossing fractions (module docstring).

    Raises:
        ConfigError: when no side of the comparison can be reported (each
            missing one named with its command), or for bad options.
    """
    from envs import split_tasks

    metrics = list(context.experiment.metrics)
    if _SCORE not in metrics:
        raise context.experiment.error(f"sample_efficiency plots {_SCORE}: list it in metrics")
    keys = split_tasks(SPLIT)
    n = min(context.episodes or len(keys), len(keys))
    sides = comparison_sides(context.options, [key.id for key in keys[:n]], metrics)
    present = [side for side in sides if side.summary is not None]
    missing = [f"{side.label}: needs {side.missing}" for side in sides if side.missing]
    if not present:
        raise context.experiment.error("nothing of the comparison to report; " + "; ".join(missing))
    name = context.experiment.name
    csv_path, png = context.out / f"{name}.csv", context.out / f"{name}.png"
    _write_csv(csv_path, present, metrics)
    _plot(png, present, n)
    header = ["side", "simulator steps", "episodes", *metrics, "MaSS passes its final score at"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for side in present:
        cells = [side.label, "-" if side.steps is None else f"{side.steps:,}"]
        cells.append(str(side.summary["episodes"]))
        for metric in metrics:
            entry = side.summary["metrics"][metric]
            cells.append(
                "n/a" if entry["mean"] is None else f"{entry['mean']:.3f} ± {entry['ci68']:.3f}"
            )
        cells.append(_fraction(side))
        lines.append("| " + " | ".join(cells) + " |")
    text = [
        f"The equal-budget comparison's own runs (`python benchmarks/budget_comparison.py`; "
        f"nothing is trained or evaluated here): the first {n} {SPLIT} episodes of each "
        "side's evaluation, mean ± 68% CI. The last column: the fraction of a baseline's "
        f"simulator steps at which the MaSS side passes its final {_SCORE}, at most (the "
        "MaSS side is measured at a few points: the learned segmenter alone, with frontier "
        "search, at the segmenter's training images, behaviour cloning on the first maps "
        "of its dataset, and the whole method at its whole budget).",
        "\n".join(lines),
    ]
    if missing:
        text.append("Not available: " + "; ".join(missing) + ".")
    return AnalysisReport("\n\n".join(text), (csv_path, png))


def _fraction(side: Side) -> str:
    if side.mass or side.label == "random":
        return ""
    if side.fraction is None:
        return "does not pass"
    return f"≤ {side.fraction:.2f} of {side.steps:,} steps"


def _write_csv(path: Path, sides: Sequence[Side], metrics: Sequence[str]) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(
            [
                "side",
                "sim_steps",
                "episodes",
                *[f"{m}{s}" for m in metrics for s in ("", "_ci68")],
                "mass_passes_at_fraction",
            ]
        )
        for side in sides:
            values = [side.summary["metrics"][m] for m in metrics]
            flat = [v[k] for v in values for k in ("mean", "ci68")]
            writer.writerow(
                [side.label, side.steps, side.summary["episodes"], *flat, side.fraction]
            )


def _plot(path: Path, sides: Sequence[Side], episodes: int) -> None:
    """Val prop_fixed_strict against simulator steps: training points, final scores."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    most = max([side.steps or 0 for side in sides] + [s for side in sides for s, _ in side.curve])
    for k, side in enumerate(sides):
        score = side.summary["metrics"][_SCORE]
        if side.curve:
            ax.plot(*zip(*side.curve, strict=True), ".--", alpha=0.6,
                    label=f"{side.label} (training val, few episodes)")  # fmt: skip
        if side.steps is None:
            ax.axhline(score["mean"], color="grey", ls=":", label=f"{side.label} (no training)")
            continue
        passes = f"; MaSS passes it: {_fraction(side)}" if _fraction(side) else ""
        shift = 0.006 * most * (k - (len(sides) - 1) / 2)  # equal steps: side by side
        ax.errorbar(
            side.steps + shift, score["mean"], yerr=score["ci68"], fmt="o", capsize=4,
            label=f"{side.label} ({episodes} val episodes{passes})",
        )  # fmt: skip
    mass = sorted(
        (side.steps, side.summary["metrics"][_SCORE]["mean"]) for side in sides if side.mass
    )
    if len(mass) > 1:  # the MaSS side's curve: segmenter alone, BC on more and more maps
        ax.plot(*zip(*mass, strict=True), "-", color="grey", alpha=0.5, zorder=0)
    ax.set_xlim(0, 1.08 * most if most else 1)
    ax.set_xlabel("simulator steps spent on training")
    ax.set_ylabel(f"val {_SCORE}")
    finals = [side.summary["metrics"][_SCORE] for side in sides]
    top = max(
        [(e["mean"] or 0) + (e["ci68"] or 0) for e in finals]
        + [v for side in sides for _, v in side.curve]
    )
    ax.set_ylim(0, max(0.1, 1.1 * top) if math.isfinite(top) else 1)
    ax.legend(fontsize=7)
    ax.set_title("Sample efficiency: MaSS (segmenter + BC search) against PPO, 68% CI", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
