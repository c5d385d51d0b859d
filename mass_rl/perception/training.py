"""Train the segmenter on ground-truth images: ``train.py algo=segmentation``.

Steps, each resumable: collect train and val images (every image paid from
the sample budget), train :class:`SegmentationNet` with cross-entropy on
random crops, saving ``last.pt`` as it goes, then evaluate on the val images and
write ``segmenter.pt``, ``metrics.json`` and ``MODEL_CARD.md``.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F
from tqdm.auto import tqdm

from envs.classes import CLASS_INDEX
from mass_rl.budget import SimStepBudget
from mass_rl.perception.images import GroundTruthImages, ImageSetConfig, collect_ground_truth_images
from mass_rl.perception.learned import load_checkpoint, save_checkpoint
from mass_rl.perception.metrics import ConfusionMatrix, ThresholdSweep
from mass_rl.perception.model import SegmentationNet, pixel_heights

_log = logging.getLogger(__name__)

__all__ = [
    "CropSampler",
    "evaluate_segmenter",
    "segmentation_step",
    "soft_dice_loss",
    "training_layout",
    "train_segmentation",
]


def train_segmentation(
    cfg: dict[str, Any], out: Path, *, budget: SimStepBudget, logger=None, progress: bool = True
) -> dict[str, Any]:
    """Collect images, train, evaluate; the metrics written to ``out/metrics.json``.

    Training draws ``steps`` batches of random crops (see :class:`CropSampler`)
    from the train images held in memory; ``last.pt`` (model, optimizer,
    schedule, step) is written every ``checkpoint_every`` steps. Each batch is
    drawn from the seed ``(seed, step)``, so a resumed run trains exactly the
    model of an uninterrupted one.

    Args:
        cfg: the ``algo`` config (see ``configs/algo/segmentation.yaml``).
        out: the run folder; rerunning with the same folder resumes.
        budget: keyword-only; the sample budget the images are paid from.
        logger: keyword-only; a torchrl logger (``log_scalar``), or None.
        progress: keyword-only; show progress bars.

    Returns:
        The metrics (``miou_all``, ``miou_pickupable``, per-class IoU, ...).

    Raises:
        ValueError: for a negative ``dice_weight`` or an unknown ``precision`` (before any
            image is rendered).
    """
    if not float(cfg.get("dice_weight", 0.0)) >= 0:
        raise ValueError(f"dice_weight must be >= 0 (0: no Dice loss), got {cfg['dice_weight']!r}")
    _autocast_dtype(cfg.get("precision", "float32"))  # refused before any image is rendered
    out.mkdir(parents=True, exist_ok=True)
    seed = int(cfg["seed"])
    train_set = ImageSetConfig(**cfg["train_images"], seed=seed)
    val_set = ImageSetConfig(**cfg["val_images"], seed=seed + 1)
    collect_ground_truth_images(
        out / "images" / "train", train_set, budget=budget, progress=progress
    )
    collect_ground_truth_images(out / "images" / "val", val_set, budget=budget, progress=progress)
    torch.manual_seed(seed)
    net = SegmentationNet.from_options(cfg)
    optimizer = torch.optim.AdamW(net.parameters(), lr=cfg["lr"], weight_decay=cfg["weight_decay"])
    steps = int(cfg["steps"])
    scheduler = torch.optim.lr_scheduler.OneCycleLR(optimizer, max_lr=cfg["lr"], total_steps=steps)
    done = _resume(out / "last.pt", net, optimizer, scheduler)
    began = time.perf_counter()
    if done < steps:
        data = GroundTruthImages(out / "images" / "train")
        sampler = CropSampler(
            data,
            crop=int(cfg["crop"]),
            object_share=float(cfg["object_crop_share"]),
            flip=bool(cfg.get("flip", False)),
            seed=seed,
        )
        weights = _class_weights(data, cfg.get("class_weighting", "none"), net.num_classes)
        _train_steps(
            net,
            optimizer,
            scheduler,
            sampler,
            cfg,
            out,
            done=done,
            weights=weights,
            logger=logger,
            progress=progress,
        )
    metrics = evaluate_segmenter(net, GroundTruthImages(out / "images" / "val"), progress=progress)
    metrics.update(
        sim_steps=budget.used,
        train_images=train_set.images,
        val_images=val_set.images,
        train_seconds_this_run=round(time.perf_counter() - began, 1),
        steps=steps,
    )
    save_checkpoint(out / "segmenter.pt", net, metrics=_scalars(metrics))
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    _write_model_card(out, cfg, metrics)
    if logger is not None:
        for name in ("miou_all", "miou_pickupable", "pixel_accuracy"):
            logger.log_scalar(f"segmentation/{name}", metrics[name], step=steps)
    return metrics


def _resume(path: Path, net: SegmentationNet, optimizer, scheduler) -> int:
    """Load ``last.pt`` into the model, optimizer and schedule if it exists; the steps done."""
    if not path.is_file():
        return 0
    saved, extra = load_checkpoint(path)
    net.load_state_dict(saved.state_dict())
    optimizer.load_state_dict(extra["optimizer"])
    scheduler.load_state_dict(extra["scheduler"])
    return int(extra["step"])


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


class CropSampler:
    """Random training crops from the train images, most of them centred on an object.

    An object crop (``object_share`` of them) first draws a class uniformly
    among those in the train images (structure excepted), then an image showing
    it, then one of its pixels near the crop's centre. Drawn by pixel instead,
    an egg (2e-5 of the pixels) would centre 100 times fewer crops than a book;
    drawn by class, every class centres as many, as in rare-class sampling
    (Hoyer et al., DAFormer, 2022). The network is fully convolutional, so it
    then runs on whole images.

    Args:
        data: the collected images (all are loaded into memory: 10 bytes a pixel).
        crop: keyword-only; crop edge in pixels (even; cut to the image size).
        object_share: keyword-only; the share of crops centred on an object.
        flip: keyword-only; mirror each crop left-right with probability 1/2 (all inputs
            and the labels: depth and pixel heights are those of the mirrored scene).
        seed: keyword-only; batch ``step`` is drawn from the seed ``(seed, step)``.

    Examples:
        >>> sampler = CropSampler(GroundTruthImages("run/images/train"), crop=128,
        ...                       object_share=0.7, seed=0)  # doctest: +SKIP
        >>> rgb, depth, label = sampler.batch(step=0, size=8)  # doctest: +SKIP
    """

    ANCHORS = 8  # pixels remembered per class and image, to centre crops on

    def __init__(
        self,
        data: GroundTruthImages,
        *,
        crop: int,
        object_share: float,
        seed: int,
        flip: bool = False,
    ):
        if not 0.0 <= object_share <= 1.0:
            raise ValueError(f"object_crop_share must be in [0, 1], got {object_share!r}")
        shards = [data.shard(k) for k in range(len(data.paths))]
        self.arrays = {
            key: np.concatenate([s[key] for s in shards]) for key in ("rgb", "depth", "label")
        }
        self.arrays["height"] = np.concatenate([_heights(s).numpy() for s in shards])
        n, h, w = self.arrays["label"].shape
        self.crop = min(int(crop), h, w) // 2 * 2
        if self.crop <= 0:
            raise ValueError(f"crop must be at least 2 pixels, got {crop!r}")
        self.object_share, self.seed, self.flip = object_share, int(seed), bool(flip)
        # batches use (seed, step); this stream only picks the remembered pixels
        self.anchors = _class_anchors(
            self.arrays["label"], self.ANCHORS, np.random.default_rng(seed)
        )

    def batch(self, *, step: int, size: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Network inputs ``(size, 5, c, c)`` and int64 labels ``(size, c, c)`` of crops."""
        rng = np.random.default_rng([self.seed, step])
        n, h, w = self.arrays["label"].shape
        picks = [self._pick(n, h, w, rng) for _ in range(size)]
        crops = {
            key: np.stack([a[i, y : y + self.crop, x : x + self.crop] for i, y, x in picks])
            for key, a in self.arrays.items()
        }
        if self.flip:  # drawn after the crops: without flips the batches stay as they were
            mirrored = rng.random(size) < 0.5
            for stack in crops.values():
                stack[mirrored] = stack[mirrored][:, :, ::-1]
        inputs = SegmentationNet.prepare(
            *(torch.from_numpy(crops[key]) for key in ("rgb", "depth", "height"))
        )
        return inputs, torch.from_numpy(crops["label"].astype(np.int64))

    def _pick(self, n: int, h: int, w: int, rng: np.random.Generator) -> tuple[int, int, int]:
        """A crop's image and top-left corner (even: output pixels keep their input alignment)."""
        c = self.crop
        if self.anchors and rng.random() < self.object_share:
            images, pixels = self.anchors[int(rng.integers(len(self.anchors)))]
            row = int(rng.integers(len(images)))
            cy, cx = divmod(int(pixels[row, rng.integers(pixels.shape[1])]), w)
            shift = rng.integers(-c // 4, c // 4 + 1, size=2)
            image, y, x = int(images[row]), cy - c // 2 + shift[0], cx - c // 2 + shift[1]
        else:
            image = int(rng.integers(n))
            y, x = rng.integers(0, h - c + 1), rng.integers(0, w - c + 1)
        y, x = int(np.clip(y, 0, h - c)), int(np.clip(x, 0, w - c))
        return image, y - y % 2, x - x % 2


def _class_anchors(
    labels: np.ndarray, k: int, rng: np.random.Generator
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per class shown (structure excepted): the images showing it, ``k`` of its pixels in each.

    Returns:
        ``(images, pixels)`` pairs, by class: int64 ``(m,)`` image indices and
        ``(m, k)`` flat pixel indices (drawn with replacement).
    """
    found: dict[int, tuple[list[int], list[np.ndarray]]] = {}
    for image, label in enumerate(labels.reshape(len(labels), -1)):
        order = np.argsort(label, kind="stable")  # pixels grouped by class
        counts = np.bincount(label)
        ends = np.cumsum(counts)
        for cls in np.flatnonzero(counts):
            if cls == CLASS_INDEX["structure"]:
                continue
            chosen = order[ends[cls] - counts[cls] + rng.integers(counts[cls], size=k)]
            images, pixels = found.setdefault(int(cls), ([], []))
            images.append(image)
            pixels.append(chosen)
    return [(np.asarray(images), np.stack(pixels)) for _, (images, pixels) in sorted(found.items())]


PRECISIONS = {"float32": None, "bfloat16": torch.bfloat16, "auto": None}


def resolve_precision(precision: str, *, flags: frozenset[str] | None = None) -> str:
    """``auto`` made concrete: bfloat16 where the CPU has bfloat16 units, else float32.

    Args:
        precision: ``float32``, ``bfloat16`` or ``auto``.
        flags: keyword-only; the CPU flags (default: detected, :func:`mass_rl.cpu.cpu_flags`).

    Returns:
        ``float32`` or ``bfloat16``.

    Raises:
        ValueError: for another value.

    Examples:
        >>> resolve_precision("auto", flags=frozenset({"avx2"}))
        'float32'
        >>> resolve_precision("auto", flags=frozenset({"avx512_bf16"}))
        'bfloat16'
    """
    from mass_rl.cpu import has_native_bfloat16

    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; valid: {', '.join(PRECISIONS)}")
    if precision != "auto":
        return precision
    return "bfloat16" if has_native_bfloat16(flags) else "float32"


def _autocast_dtype(precision: str) -> torch.dtype | None:
    """The autocast dtype of the training forward pass; None: plain float32."""
    return PRECISIONS[resolve_precision(precision)]


def _heights(arrays: dict[str, np.ndarray]) -> torch.Tensor:
    """:func:`pixel_heights` of a shard's (or a slice's) images."""
    return pixel_heights(*(torch.from_numpy(arrays[k]) for k in ("depth", "intrinsics", "pose")))


def _train_steps(
    net,
    optimizer,
    scheduler,
    sampler: CropSampler,
    cfg,
    out: Path,
    *,
    done: int,
    weights,
    logger,
    progress,
) -> None:
    """Steps ``done`` to ``cfg["steps"]``, writing ``last.pt`` every ``checkpoint_every``."""
    net.train()
    steps, every, size = int(cfg["steps"]), int(cfg["checkpoint_every"]), int(cfg["batch_size"])
    dice_weight = float(cfg.get("dice_weight", 0.0))
    precision = resolve_precision(cfg.get("precision", "float32"))
    _log.info("segmentation training in %s (precision=%s)", precision, cfg.get("precision"))
    net.to(memory_format=training_layout(precision))
    bar = tqdm(
        total=steps, initial=done, desc="segmentation training", unit="step", disable=not progress
    )
    total = 0.0
    for step in range(done, steps):
        inputs, label = sampler.batch(step=step, size=size)
        total += segmentation_step(
            net,
            optimizer,
            inputs,
            label,
            precision=precision,
            weights=weights,
            dice_weight=dice_weight,
        )
        scheduler.step()
        bar.update(1)
        if (step + 1) % every == 0 or step + 1 == steps:
            bar.set_postfix(loss=f"{total / (step % every + 1):.3f}")
            if logger is not None:
                logger.log_scalar(
                    "segmentation/train_loss", total / (step % every + 1), step=step + 1
                )
            save_checkpoint(
                out / "last.pt",
                net,
                step=step + 1,
                optimizer=optimizer.state_dict(),
                scheduler=scheduler.state_dict(),
            )
            total = 0.0
    bar.close()


def training_layout(precision: str) -> torch.memory_format:
    """The memory layout of the network and its inputs in training at ``precision``.

    bfloat16 convolutions are fast on CPUs with bfloat16 units (AMX, AVX512-BF16) only
    in channels-last layout; the weights and the optimizer stay float32 (mixed precision).

    Examples:
        >>> training_layout("float32") == torch.contiguous_format
        True
    """
    return torch.channels_last if _autocast_dtype(precision) else torch.contiguous_format


def segmentation_step(
    net: SegmentationNet,
    optimizer: torch.optim.Optimizer,
    inputs: torch.Tensor,
    label: torch.Tensor,
    *,
    precision: str = "float32",
    weights: torch.Tensor | None = None,
    dice_weight: float = 0.0,
) -> float:
    """One optimizer step of the segmenter on a batch (the training loop's and the benchmark's).

    Args:
        net: the network, in train mode, in :func:`training_layout` (set once, before
            the first step: ``net.to(memory_format=training_layout(precision))``).
        optimizer: its optimizer.
        inputs: ``(B, C_in, H, W)`` network inputs.
        label: ``(B, H, W)`` class labels.
        precision: keyword-only; ``float32``, ``bfloat16`` or ``auto`` (:func:`resolve_precision`).
        weights: keyword-only; per-class cross-entropy weights, or None.
        dice_weight: keyword-only; weight of the soft Dice loss (0: none).

    Returns:
        The batch's loss.
    """
    autocast = _autocast_dtype(precision)
    with torch.autocast("cpu", dtype=autocast, enabled=autocast is not None):
        logits = net(inputs.contiguous(memory_format=training_layout(precision)))
    target, log_probs = net.targets(label), logits.float().log_softmax(1)
    loss = F.nll_loss(log_probs, target, weight=weights)  # the cross-entropy
    if dice_weight:
        loss = loss + dice_weight * soft_dice_loss(log_probs, target)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    return loss.item()


def soft_dice_loss(log_probs: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """1 - the mean soft Dice of the classes present in ``target`` (a differentiable mIoU proxy).

    Each present class weighs the same whatever its pixel count, so small
    objects count as much as walls; written here because none of this
    project's dependencies ships a multi-class Dice loss.

    Args:
        log_probs: ``(B, C, H, W)`` log-probabilities (``logits.log_softmax(1)``,
            shared with the cross-entropy).
        target: int64 ``(B, H, W)`` class indices.

    Returns:
        A scalar in [0, 1].

    Examples:
        >>> target = torch.tensor([[[0, 1]]])
        >>> perfect = torch.tensor([[[[50.0, -50.0]], [[-50.0, 50.0]]]]).log_softmax(1)
        >>> float(soft_dice_loss(perfect, target)) < 1e-6
        True
    """
    probs, labels = log_probs.exp(), target.flatten()
    counts = torch.bincount(labels, minlength=probs.shape[1]).to(probs.dtype)
    # Per class, the probability mass on its own pixels: a gather, not a one-hot (3x faster).
    on_target = probs.gather(1, target.unsqueeze(1)).flatten()
    intersection = torch.zeros_like(counts).index_add(0, labels, on_target)
    present = counts > 0
    dice = 2 * intersection[present] / (probs.sum((0, 2, 3)) + counts)[present]
    return 1 - dice.mean()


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
            part = {key: a[begin : begin + batch_size] for key, a in arrays.items()}
            inputs = net.prepare(
                torch.from_numpy(part["rgb"]), torch.from_numpy(part["depth"]), _heights(part)
            )
            label = torch.from_numpy(part["label"].astype(np.int64))
            confidence, prediction = net.predict(inputs)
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
        f"Training: {metrics['steps']} steps, {metrics['train_seconds_this_run']:.0f} s in the"
        " run that finished it (image collection excluded)",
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
