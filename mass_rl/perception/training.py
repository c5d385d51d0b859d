"""Train the segmenter on ground-truth images: ``train.py algo=segmentation``.

Steps, each resumable: collect train and val images (every image paid from
the sample budget), train :class:`SegmentationNet` with cross-entropy,
saving ``last.pt`` after every epoch, then evaluate on the val images and
write ``segmenter.pt``, ``metrics.json`` and ``MODEL_CARD.md``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F
from tqdm.auto import tqdm

from mass_rl.budget import SimStepBudget
from mass_rl.perception.images import GroundTruthImages, ImageSetConfig, collect_ground_truth_images
from mass_rl.perception.learned import load_checkpoint, save_checkpoint
from mass_rl.perception.metrics import ConfusionMatrix, ThresholdSweep
from mass_rl.perception.model import SegmentationNet

__all__ = ["evaluate_segmenter", "train_segmentation"]


def train_segmentation(
    cfg: dict[str, Any], out: Path, *, budget: SimStepBudget, logger=None, progress: bool = True
) -> dict[str, Any]:
    """Collect images, train, evaluate; the metrics written to ``out/metrics.json``.

    Args:
        cfg: the ``algo`` config (see ``configs/algo/segmentation.yaml``).
        out: the run folder; rerunning with the same folder resumes.
        budget: keyword-only; the sample budget the images are paid from.
        logger: keyword-only; a torchrl logger (``log_scalar``), or None.
        progress: keyword-only; show progress bars.

    Returns:
        The metrics (``miou_all``, ``miou_pickupable``, per-class IoU, ...).
    """
    out.mkdir(parents=True, exist_ok=True)
    seed = int(cfg["seed"])
    train_set = ImageSetConfig(**cfg["train_images"], seed=seed)
    val_set = ImageSetConfig(**cfg["val_images"], seed=seed + 1)
    collect_ground_truth_images(
        out / "images" / "train", train_set, budget=budget, progress=progress
    )
    collect_ground_truth_images(out / "images" / "val", val_set, budget=budget, progress=progress)
    torch.manual_seed(seed)
    net = SegmentationNet(widths=cfg["widths"])
    optimizer = torch.optim.AdamW(net.parameters(), lr=cfg["lr"], weight_decay=cfg["weight_decay"])
    epochs = int(cfg["epochs"])
    data = GroundTruthImages(out / "images" / "train")
    batch = int(cfg["batch_size"])
    # Batches never straddle shards (each shard is loaded once per epoch).
    steps_per_epoch = sum(
        -(-train_set.shard_images(k) // batch) for k in range(train_set.num_shards)
    )
    scheduler = torch.optim.lr_scheduler.OneCycleLR(
        optimizer, max_lr=cfg["lr"], total_steps=epochs * steps_per_epoch
    )
    start = _resume(out / "last.pt", net, optimizer, scheduler)
    weights = _class_weights(data, cfg.get("class_weighting", "none"), net.num_classes)
    began = time.perf_counter()
    for epoch in range(start, epochs):
        loss = _train_epoch(
            net, optimizer, scheduler, data, cfg, epoch, weights=weights, progress=progress
        )
        if logger is not None:
            logger.log_scalar("segmentation/train_loss", loss, step=epoch + 1)
        save_checkpoint(
            out / "last.pt",
            net,
            epoch=epoch + 1,
            optimizer=optimizer.state_dict(),
            scheduler=scheduler.state_dict(),
        )
    metrics = evaluate_segmenter(net, GroundTruthImages(out / "images" / "val"), progress=progress)
    metrics.update(
        sim_steps=budget.used,
        train_images=train_set.images,
        val_images=val_set.images,
        train_seconds_this_run=round(time.perf_counter() - began, 1),
        epochs=epochs,
    )
    save_checkpoint(out / "segmenter.pt", net, metrics=_scalars(metrics))
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    _write_model_card(out, cfg, metrics)
    if logger is not None:
        for name in ("miou_all", "miou_pickupable", "pixel_accuracy"):
            logger.log_scalar(f"segmentation/{name}", metrics[name], step=epochs)
    return metrics


def _resume(path: Path, net: SegmentationNet, optimizer, scheduler) -> int:
    """Load ``last.pt`` into the model, optimizer and schedule if it exists; the epochs done."""
    if not path.is_file():
        return 0
    saved, extra = load_checkpoint(path)
    net.load_state_dict(saved.state_dict())
    optimizer.load_state_dict(extra["optimizer"])
    scheduler.load_state_dict(extra["scheduler"])
    return int(extra["epoch"])


CLASS_WEIGHTINGS = ("none", "inverse_sqrt_frequency")


def _class_weights(data: GroundTruthImages, mode: str, num_classes: int) -> torch.Tensor | None:
    """Cross-entropy class weights: none, or 1/sqrt(pixel frequency) over the train images.

    Structure and large furniture cover most pixels; without weights the
    small pickupable classes barely move the loss.
    """
    if mode not in CLASS_WEIGHTINGS:
        raise ValueError(f"unknown class_weighting {mode!r}; valid: {', '.join(CLASS_WEIGHTINGS)}")
    if mode == "none":
        return None
    counts = np.zeros(num_classes, np.int64)
    for k in range(len(data.paths)):
        counts += np.bincount(data.shard(k)["label"].ravel(), minlength=num_classes)
    present = counts > 0
    weights = np.ones(num_classes)
    weights[present] = 1.0 / np.sqrt(counts[present] / counts.sum())
    weights[present] /= weights[present].mean()
    return torch.tensor(weights, dtype=torch.float32)


def _train_epoch(
    net, optimizer, scheduler, data: GroundTruthImages, cfg, epoch: int, *, weights, progress
):
    """One pass, shard by shard (each shard is loaded once), shuffled from ``(seed, epoch)``."""
    net.train()
    rng = np.random.default_rng([int(cfg["seed"]), epoch])
    batch_size, total, seen = int(cfg["batch_size"]), 0.0, 0
    bar = tqdm(total=len(data), desc=f"epoch {epoch + 1}", unit="img", disable=not progress)
    for shard in rng.permutation(len(data.paths)):
        arrays = data.shard(int(shard))
        order = rng.permutation(len(arrays["rgb"]))
        for begin in range(0, len(order), batch_size):
            rows = np.sort(order[begin : begin + batch_size])
            rgb = torch.from_numpy(arrays["rgb"][rows])
            depth = torch.from_numpy(arrays["depth"][rows].astype(np.float32))
            label = torch.from_numpy(arrays["label"][rows].astype(np.int64))
            loss = F.cross_entropy(net(net.prepare(rgb, depth)), label, weight=weights)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            scheduler.step()
            total += loss.item() * len(rows)
            seen += len(rows)
            bar.update(len(rows))
    bar.close()
    return total / max(seen, 1)


@torch.inference_mode()
def evaluate_segmenter(
    net: SegmentationNet, data: GroundTruthImages, *, batch_size: int = 16, progress: bool = True
) -> dict[str, Any]:
    """mIoU (all classes present, pickupable ones), per-class IoU and the threshold sweep."""
    net.eval()
    matrix, sweep = ConfusionMatrix(num_classes=net.num_classes), ThresholdSweep()
    for shard in tqdm(range(len(data.paths)), desc="evaluate", disable=not progress):
        arrays = data.shard(shard)
        for begin in range(0, len(arrays["rgb"]), batch_size):
            rgb = torch.from_numpy(arrays["rgb"][begin : begin + batch_size])
            depth = torch.from_numpy(arrays["depth"][begin : begin + batch_size].astype(np.float32))
            label = torch.from_numpy(arrays["label"][begin : begin + batch_size].astype(np.int64))
            confidence, prediction = net(net.prepare(rgb, depth)).softmax(1).max(1)
            matrix.add(label, prediction)
            sweep.add(label, prediction, confidence)
    return {
        **matrix.summary(),
        "per_class_iou": matrix.per_class(),
        "threshold_sweep": sweep.result(),
    }


def _scalars(metrics: dict[str, Any]) -> dict[str, float]:
    return {k: v for k, v in metrics.items() if isinstance(v, int | float)}


def _write_model_card(out: Path, cfg: dict[str, Any], metrics: dict[str, Any]) -> None:
    lines = [
        "# Segmenter model card",
        "",
        "Produced by `python train.py algo=segmentation` with this `algo` config:",
        "",
        "```json",
        json.dumps(cfg, indent=2),
        "```",
        "",
        f"Simulator steps used (images rendered): {metrics['sim_steps']}",
        "",
        f"Val: miou_all {metrics['miou_all']:.3f}, miou_pickupable "
        f"{metrics['miou_pickupable']:.3f}, pixel accuracy {metrics['pixel_accuracy']:.3f}",
        "",
        "| class | IoU |",
        "|---|---|",
        *[
            f"| {name} | {'n/a' if v is None else f'{v:.3f}'} |"
            for name, v in metrics["per_class_iou"].items()
        ],
    ]
    (out / "MODEL_CARD.md").write_text("\n".join(lines) + "\n")
