"""Plain-text tables of evaluation summaries."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["format_table"]


def _fmt(value: float | None, precision: int) -> str:
    return "n/a" if value is None else f"{value:.{precision}f}"


def format_table(summary: Mapping[str, Any], *, precision: int = 4) -> str:
    """Format a summary (as returned by :func:`summarize`) as an aligned table.

    Args:
        summary: ``{"episodes": N, "metrics": {name: {"mean": m, "ci68": h}}}``.
        precision: keyword-only; decimals shown.

    Returns:
        A multi-line string: a header, one row per metric (name, mean, ±ci68)
        and a last line with the number of episodes. Missing values show as
        ``n/a``.

    Examples:
        >>> print(format_table({"episodes": 2, "metrics": {"success": {"mean": 0.5, "ci68": 0.5}}}))
        metric     mean     ±ci68
        -------  ------  --------
        success  0.5000  ± 0.5000
        episodes: 2
    """
    rows = [
        (name, _fmt(stats.get("mean"), precision), "± " + _fmt(stats.get("ci68"), precision))
        for name, stats in summary.get("metrics", {}).items()
    ]
    header = ("metric", "mean", "±ci68")
    widths = [max([len(header[i])] + [len(row[i]) for row in rows]) for i in range(3)]
    lines = [
        f"{header[0]:<{widths[0]}}  {header[1]:>{widths[1]}}  {header[2]:>{widths[2]}}",
        "  ".join("-" * w for w in widths),
    ]
    lines += [f"{a:<{widths[0]}}  {b:>{widths[1]}}  {c:>{widths[2]}}" for a, b, c in rows]
    lines.append(f"episodes: {summary.get('episodes', 0)}")
    return "\n".join(lines)
