"""Tables and plots that compare evaluations: one ``summary.json`` (an ``output_dir``) per row.

Usage::

    python -m mass_rl.evaluation.compare outputs/eval/a outputs/eval/b --out results/ab
    python -m mass_rl.evaluation.compare outputs/eval/g1 outputs/eval/g3 --sweep goals \\
        --values 1 3 --out results/budget

writes ``OUT.md`` and ``OUT.csv`` (mean and 68% CI half-width per metric and row)
and, with ``--sweep``, ``OUT.png``: each metric against the swept value.
"""

from __future__ import annotations

import argparse
import csv
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["DEFAULT_METRICS", "comparison_rows", "markdown_table", "plot_sweep", "write_csv"]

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


def markdown_table(
    rows: Mapping[str, Mapping[str, Any]], metrics: Sequence[str] = DEFAULT_METRICS
) -> str:
    """A markdown table: one row per evaluation, ``mean ± ci68`` per metric, and the episodes.

    Examples:
        >>> summary = {"episodes": 2, "metrics": {"success": {"mean": 0.5, "ci68": 0.5}}}
        >>> print(markdown_table({"run": summary}, ["success"]))
        | run | episodes | success |
        |---|---|---|
        | run | 2 | 0.500 ± 0.500 |
    """
    lines = [
        "| run | episodes | " + " | ".join(metrics) + " |",
        "|---|---|" + "---|" * len(metrics),
    ]
    for name, summary in rows.items():
        cells = [_cell(summary["metrics"].get(metric)) for metric in metrics]
        lines.append(f"| {name} | {summary['episodes']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_csv(
    path: Path, rows: Mapping[str, Mapping[str, Any]], metrics: Sequence[str] = DEFAULT_METRICS
) -> None:
    """:func:`markdown_table` as CSV: ``run, episodes, <metric>, <metric>_ci68, ...``."""
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["run", "episodes", *[f"{m}{s}" for m in metrics for s in ("", "_ci68")]])
        for name, summary in rows.items():
            values = [summary["metrics"].get(m, {}) for m in metrics]
            flat = [v.get(k) for v in values for k in ("mean", "ci68")]
            writer.writerow([name, summary["episodes"], *flat])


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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4))
    summaries = list(rows.values())
    for metric in metrics:
        means = [s["metrics"][metric]["mean"] for s in summaries]
        cis = [s["metrics"][metric]["ci68"] for s in summaries]
        ax.errorbar(values, means, yerr=cis, marker="o", capsize=3, label=metric)
    ax.set_xlabel(label)
    ax.set_xticks(list(values), [f"{v:g}" for v in values])
    ax.set_ylim(0, 1)
    ax.set_title(title or f"{summaries[0]['episodes']} episodes per point, 68% CI", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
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
