"""Tables and plots that compare evaluations: one ``summary.json`` (an ``output_dir``) per row.

Usage::

    python -m mass_rl.evaluation.compare outputs/eval/a outputs/eval/b --out results/ab
    python -m mass_rl.evaluation.compare outputs/eval/g1 outputs/eval/g3 --sweep goals \\
        --values 1 3 --out results/budget

writes ``OUT.md`` and ``OUT.csv`` (mean and 68% CI half-width per metric and row)
and, with ``--sweep``, ``OUT.png``: each metric against the swept value.

Rows may be keyed by tuples (``key_header`` names their columns, e.g. a label and a
split) and carry reference numbers (a paper's) shown beside the measured ones;
:func:`plot_sweep_panels` and :func:`plot_bars` draw one panel per metric with a
series (e.g. a split) per line or bar: :mod:`mass_rl.experiments` uses them.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "DEFAULT_METRICS",
    "comparison_rows",
    "markdown_table",
    "plot_bars",
    "plot_sweep",
    "plot_sweep_panels",
    "write_csv",
]

DEFAULT_METRICS = (
    "prop_fixed_strict",
    "success",
    "prop_changed_seen_walkthrough",
    "prop_changed_seen_unshuffle",
)


def comparison_rows(dirs: Sequence[Path | str]) -> dict[str, dict[str, Any]]:
    """Each evaluation's summary, keyed by its directory's name.

    Raises:
        FileNotFoundError: for a directory without ``summary.json``.
    """
    rows = {}
    for directory in map(Path, dirs):
        path = directory / "summary.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path} does not exist: run evaluate.py with that output_dir")
        rows[directory.name] = json.loads(path.read_text())
    return rows


#: A row's key: a name, or one cell per ``key_header`` column (e.g. ``("MaSS", "val")``).
RowKey = str | tuple[str, ...]


def markdown_table(
    rows: Mapping[RowKey, Mapping[str, Any]],
    metrics: Sequence[str] = DEFAULT_METRICS,
    *,
    key_header: Sequence[str] = ("run",),
    reference: Mapping[RowKey, Mapping[str, float]] | None = None,
    reference_name: str = "paper",
) -> str:
    """A markdown table: one row per evaluation, ``mean ± ci68`` per metric, and the episodes.

    Args:
        rows: summaries (``summary.json``'s form) by row key.
        metrics: the metric columns, in order.
        key_header: keyword-only; the names of the key columns (one per cell of
            a tuple key).
        reference: keyword-only; numbers to show beside the measured ones, by
            row key and metric: a ``"<reference_name> <metric>"`` column for each
            metric of ``metrics`` that some row has (empty where a row has none).
        reference_name: keyword-only; what the reference columns are called.

    Returns:
        The table, without a trailing newline.

    Examples:
        >>> summary = {"episodes": 2, "metrics": {"success": {"mean": 0.5, "ci68": 0.5}}}
        >>> print(markdown_table({"run": summary}, ["success"]))
        | run | episodes | success |
        |---|---|---|
        | run | 2 | 0.500 ± 0.500 |
        >>> print(markdown_table({("MaSS", "val"): summary}, ["success"],
        ...                      key_header=("label", "split"),
        ...                      reference={("MaSS", "val"): {"success": 0.063}}))
        | label | split | episodes | success | paper success |
        |---|---|---|---|---|
        | MaSS | val | 2 | 0.500 ± 0.500 | 0.0630 |
    """
    referenced = _referenced(reference, metrics)
    header = [*key_header, "episodes", *metrics, *[f"{reference_name} {m}" for m in referenced]]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for key, summary in rows.items():
        cells = [_cell(summary["metrics"].get(metric)) for metric in metrics]
        known = (reference or {}).get(key, {})
        cells += ["" if known.get(m) is None else f"{known[m]:.4f}" for m in referenced]
        lines.append("| " + " | ".join([*_key_cells(key), str(summary["episodes"]), *cells]) + " |")
    return "\n".join(lines)


def write_csv(
    path: Path,
    rows: Mapping[RowKey, Mapping[str, Any]],
    metrics: Sequence[str] = DEFAULT_METRICS,
    *,
    key_header: Sequence[str] = ("run",),
    reference: Mapping[RowKey, Mapping[str, float]] | None = None,
    reference_name: str = "paper",
) -> None:
    """:func:`markdown_table` as CSV: ``run, episodes, <metric>, <metric>_ci68, ...``.

    The key columns are ``key_header``'s; the reference's numbers come last, as
    ``<reference_name>_<metric>`` (empty where a row has none).

    Args:
        path: the CSV file.
        rows: summaries by row key.
        metrics: the metrics, in order.
        key_header: keyword-only; as :func:`markdown_table`'s.
        reference: keyword-only; as :func:`markdown_table`'s.
        reference_name: keyword-only; as :func:`markdown_table`'s.
    """
    referenced = _referenced(reference, metrics)
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(
            [
                *key_header,
                "episodes",
                *[f"{m}{s}" for m in metrics for s in ("", "_ci68")],
                *[f"{reference_name}_{m}" for m in referenced],
            ]
        )
        for key, summary in rows.items():
            values = [summary["metrics"].get(m, {}) for m in metrics]
            flat = [v.get(k) for v in values for k in ("mean", "ci68")]
            known = (reference or {}).get(key, {})
            writer.writerow(
                [*_key_cells(key), summary["episodes"], *flat, *[known.get(m) for m in referenced]]
            )


def _key_cells(key: RowKey) -> list[str]:
    return [str(cell) for cell in key] if isinstance(key, tuple) else [str(key)]


def _referenced(
    reference: Mapping[RowKey, Mapping[str, float]] | None, metrics: Sequence[str]
) -> list[str]:
    """The metrics, in order, that some row of ``reference`` gives a number for."""
    given = {m for known in (reference or {}).values() for m, v in known.items() if v is not None}
    return [m for m in metrics if m in given]


def plot_sweep(
    path: Path,
    values: Sequence[float],
    rows: Mapping[str, Mapping[str, Any]],
    *,
    label: str,
    metrics: Sequence[str] = DEFAULT_METRICS,
    title: str = "",
) -> None:
    """Each metric (mean, 68% CI band) against the swept ``values``, one per row in order."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    summaries = list(rows.values())
    for metric in metrics:
        _sweep_line(ax, values, summaries, metric, label=metric)
    _sweep_axis(ax, values, label)
    ax.set_ylim(0, 1)
    ax.set_title(title or f"{summaries[0]['episodes']} episodes per point, 68% CI", fontsize=9)
    ax.legend(fontsize=8)
    _save(fig, path)


def plot_sweep_panels(
    path: Path,
    values: Sequence[float],
    series: Mapping[str, Sequence[Mapping[str, Any]]],
    *,
    label: str,
    metrics: Sequence[str] = DEFAULT_METRICS,
    title: str = "",
) -> None:
    """One panel per metric, on its own scale: a line per series against the swept ``values``.

    As the paper's Figures 3 and 4: counts (``num_newly_misplaced``) and shares
    (``success``) each get their own axis.

    Args:
        path: the PNG file.
        values: the swept value of each point, in order.
        series: summaries by series name (e.g. a split), one per value in order;
            a missing metric leaves a gap.
        label: keyword-only; the swept setting's name (the x axis).
        metrics: keyword-only; a panel each, in order.
        title: keyword-only; the figure's title.

    Examples:
        >>> import tempfile
        >>> point = {"episodes": 2, "metrics": {"success": {"mean": 0.5, "ci68": 0.1}}}
        >>> path = Path(tempfile.mkdtemp()) / "sweep.png"
        >>> plot_sweep_panels(path, [1, 3], {"val": [point, point]}, label="goals",
        ...                   metrics=["success"])
        >>> path.stat().st_size > 0
        True
    """
    plt = _pyplot()
    fig, axes = _panels(plt, len(metrics))
    for ax, metric in zip(axes, metrics, strict=True):
        for name, summaries in series.items():
            _sweep_line(ax, values, summaries, metric, label=name)
        _sweep_axis(ax, values, label)
        ax.set_title(metric, fontsize=9)
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    _save(fig, path)


def plot_bars(
    path: Path,
    series: Mapping[str, Mapping[str, Mapping[str, Any]]],
    *,
    metrics: Sequence[str] = DEFAULT_METRICS,
    title: str = "",
) -> None:
    """One panel per metric: a bar per row and series (e.g. a split), with its 68% CI.

    Args:
        path: the PNG file.
        series: summaries by series name, then by row name; rows go along the
            x axis in the order they first appear, a series' bars side by side.
        metrics: keyword-only; a panel each, in order.
        title: keyword-only; the figure's title.

    Examples:
        >>> import tempfile
        >>> row = {"episodes": 2, "metrics": {"success": {"mean": 0.5, "ci68": 0.1}}}
        >>> path = Path(tempfile.mkdtemp()) / "bars.png"
        >>> plot_bars(path, {"val": {"a": row, "b": row}}, metrics=["success"])
        >>> path.stat().st_size > 0
        True
    """
    plt = _pyplot()
    fig, axes = _panels(plt, len(metrics))
    names = list(dict.fromkeys(name for rows in series.values() for name in rows))
    width = 0.8 / len(series)
    for ax, metric in zip(axes, metrics, strict=True):
        for i, (series_name, rows) in enumerate(series.items()):
            shift = (i - (len(series) - 1) / 2) * width
            xs = [x + shift for x, name in enumerate(names) if name in rows]
            means, cis = _means_cis([rows[name] for name in names if name in rows], metric)
            ax.bar(xs, means, width, yerr=cis, capsize=3, label=series_name)
        ax.set_xticks(range(len(names)), names, rotation=30, ha="right", fontsize=8)
        ax.set_title(metric, fontsize=9)
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    _save(fig, path)


def _pyplot() -> Any:
    """matplotlib's pyplot on the Agg backend: files only, no display needed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _panels(plt: Any, count: int, *, columns: int = 3) -> tuple[Any, list[Any]]:
    """``count`` axes in rows of at most ``columns``; the grid's spare cells hidden."""
    cols = min(count, columns)
    rows = math.ceil(count / cols)
    fig, grid = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.4 * rows), squeeze=False)
    axes = list(grid.flat)
    for spare in axes[count:]:
        spare.set_visible(False)
    return fig, axes[:count]


def _means_cis(
    summaries: Sequence[Mapping[str, Any]], metric: str
) -> tuple[list[float], list[float]]:
    """Each summary's mean and CI of ``metric``: NaN (nothing drawn) where it has none."""
    entries = [s["metrics"].get(metric) or {} for s in summaries]
    means = [math.nan if e.get("mean") is None else e["mean"] for e in entries]
    cis = [0.0 if e.get("ci68") is None else e["ci68"] for e in entries]
    return means, cis


def _sweep_line(
    ax: Any,
    values: Sequence[float],
    summaries: Sequence[Mapping[str, Any]],
    metric: str,
    *,
    label: str,
) -> None:
    means, cis = _means_cis(summaries, metric)
    ax.errorbar(values, means, yerr=cis, marker="o", capsize=3, label=label)


def _sweep_axis(ax: Any, values: Sequence[float], label: str) -> None:
    ax.set_xlabel(label)
    ax.set_xticks(list(values), [f"{v:g}" for v in values])
    ax.grid(alpha=0.3)


def _save(fig: Any, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _cell(entry: Mapping[str, float] | None) -> str:
    if entry is None or entry.get("mean") is None:
        return "n/a"
    return f"{entry['mean']:.3f} ± {entry['ci68']:.3f}"


def main(argv: Sequence[str] | None = None) -> None:
    """Command line: see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dirs", nargs="+", help="evaluate.py output_dirs, one per row")
    parser.add_argument("--out", required=True, help="writes OUT.md, OUT.csv (and OUT.png)")
    parser.add_argument("--metrics", nargs="+", default=list(DEFAULT_METRICS))
    parser.add_argument("--sweep", default="", help="the swept setting's name: also plot")
    parser.add_argument("--values", nargs="+", type=float, help="its value per directory")
    args = parser.parse_args(argv)
    if args.sweep and (not args.values or len(args.values) != len(args.dirs)):
        parser.error("--sweep needs one --values entry per directory")
    rows = comparison_rows(args.dirs)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    table = markdown_table(rows, args.metrics)
    out.with_suffix(".md").write_text(table + "\n")
    write_csv(out.with_suffix(".csv"), rows, args.metrics)
    if args.sweep:
        plot_sweep(
            out.with_suffix(".png"), args.values, rows, label=args.sweep, metrics=args.metrics
        )
    print(table)


if __name__ == "__main__":
    main()
