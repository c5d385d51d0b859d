"""The learning-curve figure every baseline writes: return and val score against simulator steps."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["plot_learning_curve"]


def plot_learning_curve(path: Path, rows: Sequence[Mapping[str, Any]], *, title: str) -> None:
    """Plot ``episode_return`` (and ``val_prop_fixed_strict`` where present) against ``sim_steps``.

    Args:
        path: the PNG to write.
        rows: one mapping per point, each with ``sim_steps`` and optionally
            ``episode_return`` and ``val_prop_fixed_strict`` (rows without a value skip it).
        title: keyword-only; the figure's title.

    Examples:
        >>> plot_learning_curve(Path("curve.png"), [{"sim_steps": 10, "episode_return": 1.0}],
        ...                     title="PPO")  # doctest: +SKIP
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4))
    returns = [
        (r["sim_steps"], r["episode_return"]) for r in rows if r.get("episode_return") is not None
    ]
    if returns:
        ax.plot(
            *zip(*returns, strict=True),
            ".-",
            color="tab:blue",
            alpha=0.7,
            label="train episode return",
        )
    ax.set_xlabel("simulator steps")
    ax.set_ylabel("episode return (train episodes)", color="tab:blue")
    scores = [
        (r["sim_steps"], r["val_prop_fixed_strict"])
        for r in rows
        if r.get("val_prop_fixed_strict") is not None
    ]
    if scores:
        val = ax.twinx()
        val.plot(*zip(*scores, strict=True), "o-", color="tab:red", label="val prop_fixed_strict")
        val.set_ylabel("val prop_fixed_strict", color="tab:red")
        val.set_ylim(bottom=0)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
