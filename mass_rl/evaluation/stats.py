"""Aggregate per-episode metrics: means and 68% confidence intervals.

The paper (MaSS, Table 1) and the RoomR leaderboard report each metric as
``mean ± h`` where ``h`` is the half-width of the 68% confidence interval, i.e.
the standard error of the mean (sample standard deviation with ``ddof=1``
divided by ``sqrt(n)``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from numbers import Real
from typing import Any

import numpy as np

__all__ = ["mean_ci68", "summarize"]


def mean_ci68(values: Iterable[float]) -> tuple[float, float]:
    """Mean and half-width of the 68% confidence interval of ``values``.

    The half-width is the standard error of the mean,
    ``std(values, ddof=1) / sqrt(n)``; it is ``0.0`` when fewer than two values
    are given.

    Args:
        values: finite numbers (bools count as 0/1).

    Returns:
        ``(mean, ci68)`` as Python floats.

    Raises:
        ValueError: if ``values`` is empty, not one-dimensional or holds a
            non-finite number.

    Examples:
        >>> mean_ci68([1.0, 2.0, 3.0, 4.0])  # doctest: +ELLIPSIS
        (2.5, 0.6454...)
        >>> mean_ci68([0.5])
        (0.5, 0.0)
    """
    arr = np.asarray(list(values), dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"mean_ci68 expects a flat sequence of numbers, got shape {arr.shape}")
    n = arr.size
    if n == 0:
        raise ValueError("mean_ci68 needs at least one value, got none")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"mean_ci68 got non-finite values: {arr[~np.isfinite(arr)].tolist()}")
    mean = float(arr.mean())
    if n < 2:
        return mean, 0.0
    return mean, float(arr.std(ddof=1) / math.sqrt(n))


def _metric_values(records: Sequence[Mapping[str, Any]], name: str) -> list[float]:
    values: list[float] = []
    for i, record in enumerate(records):
        value = record.get(name)
        if value is None:
            continue
        if isinstance(value, np.generic):
            value = value.item()
        if not isinstance(value, Real):
            raise TypeError(
                f"metric {name!r} of record {i} (id {record.get('id')!r}) is not a number: "
                f"{value!r}"
            )
        value = float(value)
        if math.isfinite(value):
            values.append(value)
    return values


def summarize(records: Sequence[Mapping[str, Any]], metric_names: Iterable[str]) -> dict[str, Any]:
    """Summarize episode records into the ``summary.json`` format.

    For each metric the mean and 68% CI half-width are computed over the
    records where the metric is present and finite; records where it is
    missing, ``None`` (how the store writes NaN) or infinite are left out of
    that metric. A metric with no usable value gets ``None`` for both numbers.

    Args:
        records: episode records (flat dicts, one per episode).
        metric_names: names of the metrics to summarize, in output order.

    Returns:
        ``{"episodes": N, "metrics": {name: {"mean": m, "ci68": h}}}`` with
        ``N = len(records)``.

    Raises:
        TypeError: if a metric value is not a number.

    Examples:
        >>> records = [{"success": 1.0}, {"success": 0.0}]
        >>> summarize(records, ["success"])
        {'episodes': 2, 'metrics': {'success': {'mean': 0.5, 'ci68': 0.5}}}
    """
    metrics: dict[str, dict[str, float | None]] = {}
    for name in metric_names:
        values = _metric_values(records, name)
        if values:
            mean, ci68 = mean_ci68(values)
            metrics[name] = {"mean": mean, "ci68": ci68}
        else:
            metrics[name] = {"mean": None, "ci68": None}
    return {"episodes": len(records), "metrics": metrics}
