"""Behaviour cloning of the expert search (paper, Eq. 2): ``python train.py algo=bc``.

:func:`train_bc` collects (or reuses) the dataset of
:mod:`~mass_rl.search.dataset` within the simulator-step budget, trains a
:class:`~mass_rl.search.SemanticSearchPolicy` by cross-entropy against the
expert distribution over the reachable cells (Adam), holds out a share of
the train episodes to watch the loss, evaluates the result on val episodes
with ``MassAgent(search=learned)``, and writes ``search.pt``, ``last.pt``
(the resume point), ``metrics.json``, ``learning_curve.png`` and
``MODEL_CARD.md``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from tqdm.auto import tqdm

from mass_rl.budget import SimStepBudget
from mass_rl.search.dataset import BEHAVIOURS, CollectionConfig, collect_dataset, load_dataset
from mass_rl.search.network import SemanticSearchPolicy, masked_log_probs, save_search_checkpoint
from mass_rl.search.observation import from_uint8

__all__ = ["imitation_loss", "train_bc", "write_model_card"]

#: ``validate(checkpoint, output_dir, cfg) -> summary`` (``evaluate.py``'s summary.json).
Validator = Callable[[Path, Path, dict], dict]


def imitation_loss(net: SemanticSearchPolicy, batch) -> torch.Tensor:
    """Cross-entropy of the policy's masked softmax against the expert distribution.

    Args:
        net: the policy.
        batch: a tensordict with ``observation`` (uint8), ``mask`` and ``expert``.

    Returns:
        The mean over the batch.
    """
    mask = batch["mask"]
    log_probs = masked_log_probs(net(from_uint8(batch["observation"])), mask)
    return -(batch["expert"].float() * log_probs.masked_fill(~mask, 0.0)).flatten(1).sum(1).mean()


def train_bc(
    cfg: dict[str, Any],
    out: Path,
    *,
    budget: SimStepBudget,
    logger=None,
    progress: bool = True,
    validate: Validator | None = None,
) -> dict[str, Any]:
    """Collect, train and evaluate the learned search (module docs).

    Args:
        cfg: the ``algo`` config (``configs/algo/bc.yaml``).
        out: the output directory (rerunning with it resumes).
        budget: keyword-only; the sample budget collection is paid from.
        logger: keyword-only; a torchrl logger (``log_scalar``), or None.
        progress: keyword-only; show progress bars.
        validate: keyword-only; evaluates a checkpoint on val episodes; None skips it.

    Returns:
        The metrics written to ``metrics.json``.
    """
    _check_behaviour(cfg)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    collection = CollectionConfig(
        split="train",
        seed=int(cfg["seed"]),
        segmenter=str(cfg["segmenter"]),
        detection_threshold=float(cfg["detection_threshold"]),
        weights=dict(cfg["behaviour"]),
        policy=str(cfg.get("behaviour_checkpoint") or ""),
        goals_per_phase=int(cfg["goals_per_phase"]),
        explore_steps=tuple(cfg["explore_steps"]),
        width=int(cfg["width"]),
        height=int(cfg["height"]),
    )
    episodes = collect_dataset(
        collection,
        out / "dataset" / "episodes",
        maps=int(cfg["maps"]),
        budget=budget,
        workers=int(cfg["workers"]),
        progress=progress,
    )
    held_out = max(1, round(len(episodes) * float(cfg["held_out_share"])))
    train_set = load_dataset(
        out / "dataset" / "episodes", episodes[:-held_out], out / "storage" / "train"
    )
    check_set = load_dataset(
        out / "dataset" / "episodes", episodes[-held_out:], out / "storage" / "held_out"
    )
    collect_seconds = time.perf_counter() - started

    torch.manual_seed(int(cfg["seed"]))
    net = SemanticSearchPolicy(hidden=int(cfg["hidden"]), dilations=tuple(cfg["dilations"]))
    optimizer = torch.optim.Adam(net.parameters(), lr=float(cfg["lr"]))
    batch_size = int(cfg["batch_size"])
    steps_per_epoch = math.ceil(len(train_set) / batch_size)
    total_steps = int(cfg["epochs"]) * steps_per_epoch
    last = out / "last.pt"
    step, history = _resume(last, net, optimizer)
    bar = tqdm(total=total_steps, initial=step, desc="train search", disable=not progress)
    net.train()
    while step < total_steps:
        epoch, position = divmod(step, steps_per_epoch)
        order = torch.randperm(
            len(train_set), generator=torch.Generator().manual_seed(int(cfg["seed"]) * 1000 + epoch)
        )
        loss = imitation_loss(
            net, train_set[order[position * batch_size : (position + 1) * batch_size]]
        )
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        step += 1
        history["train"].append((step, loss.item()))
        bar.update()
        if logger is not None:
            logger.log_scalar("bc/loss", loss.item(), step=step)
        if step % steps_per_epoch == 0 or step == total_steps:
            held = _held_out_loss(net, check_set, batch_size)
            history["held_out"].append((step, held))
            bar.set_postfix(held_out_loss=f"{held:.3f}")
            if logger is not None:
                logger.log_scalar("bc/held_out_loss", held, step=step)
        if step % int(cfg["checkpoint_every"]) == 0 or step == total_steps:
            torch.save(
                {
                    "step": step,
                    "net": net.state_dict(),
                    "optimizer": optimizer.state_dict(),
                    "history": history,
                },
                last,
            )
    bar.close()
    net.eval()
    metrics: dict[str, Any] = {
        "sim_steps": budget.used,
        "segmenter_sim_steps": _segmenter_sim_steps(collection.segmenter),
        "maps": len(train_set) + len(check_set),
        "train_maps": len(train_set),
        "episodes": len(episodes),
        "steps": total_steps,
        "final_train_loss": history["train"][-1][1],
        "held_out_loss": history["held_out"][-1][1],
        "collect_seconds_this_run": collect_seconds,
        "seconds_this_run": time.perf_counter() - started,
    }
    metrics["sim_steps_total"] = metrics["sim_steps"] + metrics["segmenter_sim_steps"]
    checkpoint = out / "search.pt"
    save_search_checkpoint(checkpoint, net, config=cfg, metrics=metrics)
    if validate is not None and int(cfg["val_episodes"]) > 0:
        summary = validate(checkpoint, out / "val", cfg)
        for name in ("prop_fixed_strict", "success", "prop_fixed"):
            metrics[f"val_{name}"] = summary["metrics"][name]["mean"]
            metrics[f"val_{name}_ci68"] = summary["metrics"][name]["ci68"]
        metrics["val_episodes"] = summary["episodes"]
        save_search_checkpoint(checkpoint, net, config=cfg, metrics=metrics)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    write_model_card(out, cfg, metrics)
    _plot_curve(out / "learning_curve.png", history, metrics)
    if logger is not None:
        for name, value in metrics.items():
            logger.log_scalar(f"bc/{name}", float(value), step=total_steps)
    return metrics


def _check_behaviour(cfg: dict[str, Any]) -> None:
    """Refuse an unknown behaviour, or ``learned`` without a checkpoint, before any work."""
    weights = dict(cfg["behaviour"])
    unknown = set(weights) - set(BEHAVIOURS)
    if unknown or not weights or min(weights.values()) < 0 or not sum(weights.values()) > 0:
        raise ValueError(
            f"algo.behaviour must give weights >= 0 (positive sum) to {', '.join(BEHAVIOURS)};"
            f" got {weights}"
        )
    if weights.get("learned", 0) > 0 and not cfg.get("behaviour_checkpoint"):
        raise ValueError("algo.behaviour uses 'learned': set algo.behaviour_checkpoint=FILE")


def _resume(path: Path, net: SemanticSearchPolicy, optimizer) -> tuple[int, dict[str, list]]:
    """Load ``last.pt`` if it exists: the step reached and the loss history."""
    if not path.is_file():
        return 0, {"train": [], "held_out": []}
    state = torch.load(path, map_location="cpu", weights_only=True)
    net.load_state_dict(state["net"])
    optimizer.load_state_dict(state["optimizer"])
    history = {k: [tuple(v) for v in values] for k, values in state["history"].items()}
    return int(state["step"]), history


@torch.no_grad()
def _held_out_loss(net: SemanticSearchPolicy, data, batch_size: int) -> float:
    net.eval()
    total = 0.0
    for start in range(0, len(data), batch_size):
        batch = data[torch.arange(start, min(start + batch_size, len(data)))]
        total += imitation_loss(net, batch).item() * len(batch)
    net.train()
    return total / len(data)


def _segmenter_sim_steps(checkpoint: str) -> int:
    """The images the segmenter was trained on, from its checkpoint (0 if it says nothing)."""
    from mass_rl.perception.learned import load_checkpoint

    return int(load_checkpoint(checkpoint)[1].get("metrics", {}).get("sim_steps", 0))


def _plot_curve(path: Path, history: dict[str, list], metrics: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4))
    steps, losses = zip(*history["train"], strict=True)
    window = max(1, len(losses) // 50)
    smooth = torch.tensor(losses).unfold(0, window, window).mean(1)
    ax.plot(torch.tensor(steps).unfold(0, window, window)[:, -1], smooth, label="train (mean)")
    if history["held_out"]:
        ax.plot(*zip(*history["held_out"], strict=True), "o-", label="held-out train episodes")
    ax.set_xlabel("update")
    ax.set_ylabel("cross-entropy to the expert")
    title = f"BC search: {metrics['maps']} maps, {metrics['sim_steps']:,} sim steps"
    if "val_prop_fixed_strict" in metrics:
        title += (
            f"\nval prop_fixed_strict {metrics['val_prop_fixed_strict']:.3f}"
            f" ± {metrics['val_prop_fixed_strict_ci68']:.3f} ({metrics['val_episodes']} episodes)"
        )
    ax.set_title(title, fontsize=9)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_model_card(out: Path, cfg: dict[str, Any], metrics: dict[str, Any]) -> None:
    """``out/MODEL_CARD.md``: the command's config, data, budget, losses and val figures."""
    lines = [
        "# Semantic search model card",
        "",
        "`SemanticSearchPolicy` (mass_rl/search/network.py), produced by"
        " `python train.py algo=bc` with this `algo` config:",
        "",
        "```json",
        json.dumps(cfg, indent=2),
        "```",
        "",
        f"Data: {metrics['maps']} maps from {metrics['episodes']} train-split episodes"
        f" ({metrics['train_maps']} trained on, the rest held out)",
        "",
        f"Simulator steps: {metrics['sim_steps']} collecting, {metrics['segmenter_sim_steps']}"
        f" for the segmenter's images, {metrics['sim_steps_total']} in all",
        "",
        f"Training: {metrics['steps']} updates; cross-entropy to the expert"
        f" {metrics['final_train_loss']:.3f} (last batch), {metrics['held_out_loss']:.3f}"
        " (held-out train episodes)",
        "",
        f"Wall time of the run that finished it: {metrics['seconds_this_run'] / 60:.1f} min"
        f" ({metrics['collect_seconds_this_run'] / 60:.1f} min collecting)",
    ]
    if "val_prop_fixed_strict" in metrics:
        lines += [
            "",
            f"Val ({metrics['val_episodes']} episodes, learned segmenter, learned search):"
            f" prop_fixed_strict {metrics['val_prop_fixed_strict']:.3f}"
            f" ± {metrics['val_prop_fixed_strict_ci68']:.3f},"
            f" success {metrics['val_success']:.3f} ± {metrics['val_success_ci68']:.3f}"
            " (mean ± 68% CI half-width)",
        ]
    (out / "MODEL_CARD.md").write_text("\n".join(lines) + "\n")
