"""Evaluate a segmentation checkpoint on val images, and draw what it sees.

A Hydra app (``configs/segmentation_eval.yaml``; ``--help`` lists the options)::

    python -m mass_rl.evaluation.segmentation checkpoint=checkpoints/segmenter.pt images=500

It renders ``images`` ground-truth images of the ``split`` (the same view
sampler as training, :class:`~mass_rl.perception.images.ImageSetConfig`, with
its own seed; kept in ``out/images`` and reused by a rerun), evaluates the
checkpoint on them and prints JSON lines: ``miou_all``, ``miou_pickupable``,
``pixel_accuracy``, one ``iou`` line per class, and one ``threshold_sweep``
line per confidence threshold (precision and recall of the pixels kept). The
same lines go to ``out/metrics.jsonl``; ``out/segmentation.png`` shows RGB,
ground truth, prediction and the prediction kept at the ``threshold`` (black:
dropped, below it) for the ``show`` views with the most non-structure pixels,
with a legend of the classes in them.
"""

from __future__ import annotations

import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from matplotlib.patches import Patch
from omegaconf import DictConfig

from envs.cli import ConfigError, run_app
from envs.show import class_colors, class_handles, new_figure, side_legend
from envs.tasks import SPLITS
from mass_rl.perception.images import GroundTruthImages, ImageSetConfig, collect_ground_truth_images
from mass_rl.perception.learned import LearnedSegmenter
from mass_rl.perception.training import evaluate_segmenter

__all__ = ["check_options", "evaluation_records", "main", "save_segmentation_figure"]

_log = logging.getLogger(__name__)  # status lines; the JSON lines on stdout are the output

_TYPES = {
    "checkpoint": str,
    "split": str,
    "images": int,
    "width": int,
    "height": int,
    "seed": int,
    "object_view_share": float,
    "show": int,
    "threshold": float,
    "out": str,
}
_KIND_NAMES = {str: "a string", int: "an integer", float: "a number"}


def check_options(cfg: DictConfig) -> dict:
    """Check the options of ``configs/segmentation_eval.yaml`` (``cfg``).

    Args:
        cfg: the composed config.

    Returns:
        The options as a plain dict, numbers as their types.

    Raises:
        ConfigError: for a value of the wrong type or out of range.

    Examples:
        >>> from envs.cli import compose_config
        >>> options = check_options(compose_config("segmentation_eval", ["images=20"]))
        >>> options["images"], options["split"]
        (20, 'val')
    """
    options = {}
    for key, kind in _TYPES.items():
        value = cfg[key]
        # YAML's 1 is a fine float; a bool is no number, a float no integer.
        if isinstance(value, bool) or not isinstance(
            value, (int, float) if kind is float else kind
        ):
            raise ConfigError(f"{key} must be {_KIND_NAMES[kind]}, got {value!r}")
        options[key] = kind(value)
    if options["split"] not in SPLITS:
        raise ConfigError(f"split must be one of {', '.join(SPLITS)}, got {options['split']!r}")
    if min(options["images"], options["width"], options["height"]) < 1 or options["show"] < 0:
        raise ConfigError("images, width and height must be >= 1 and show >= 0")
    for key in ("threshold", "object_view_share"):
        if not 0 <= options[key] <= 1:
            raise ConfigError(f"{key} must be in [0, 1], got {options[key]}")
    return options


def evaluation_records(metrics: dict) -> list[dict]:
    """The JSON lines of :func:`~mass_rl.perception.training.evaluate_segmenter`'s metrics."""
    records = [
        {"name": name, "value": metrics[name]}
        for name in ("miou_all", "miou_pickupable", "pixel_accuracy")
    ]
    records += [
        {"name": "iou", "class": name, "value": value}
        for name, value in metrics["per_class_iou"].items()
    ]
    records += [{"name": "threshold_sweep", **row} for row in metrics["threshold_sweep"]]
    return records


def save_segmentation_figure(
    path: Path,
    data: GroundTruthImages,
    segmenter: LearnedSegmenter,
    *,
    count: int,
    threshold: float,
    title: str = "",
) -> None:
    """Draw RGB, ground truth, prediction and the prediction kept at ``threshold``, a row a view.

    The rows are the ``count`` views of the first shard with the most
    non-structure pixels; in the last column, black marks the pixels dropped
    (predicted with a confidence below ``threshold``). A legend names the
    classes of the ground truth and the predictions shown, most pixels first.

    Args:
        path: the PNG to write.
        data: the image set.
        segmenter: the segmenter to draw the predictions of.
        count: keyword-only; how many views (rows).
        threshold: keyword-only; the confidence the last column keeps.
        title: keyword-only; the figure's title.
    """
    colors = class_colors()
    shard = data.shard(0)
    # The views with the most non-structure pixels: where there is something to segment.
    busiest = np.sort(np.argsort(-(shard["label"] > 0).sum((1, 2)), kind="stable")[:count])
    shard = {key: a[busiest] for key, a in shard.items()}
    count = len(busiest)
    tensors = {key: torch.from_numpy(a) for key, a in shard.items()}
    seg = segmenter(
        tensors["rgb"], tensors["depth"].float(), tensors["intrinsics"], tensors["pose"]
    )
    predicted, kept = seg.class_index.numpy(), (seg.confidence >= threshold).numpy()
    fig = new_figure((15, 3 * count + 0.6))
    grid = fig.add_gridspec(count, 5, width_ratios=(1, 1, 1, 1, 1.1))
    axes = np.array([[fig.add_subplot(grid[r, c]) for c in range(4)] for r in range(count)])
    legend_ax = fig.add_subplot(grid[:, 4])  # a column of its own: the legend spans the rows
    legend_ax.axis("off")
    titles = ("RGB", "ground truth", "prediction", f"kept: confidence >= {threshold}")
    for row in range(count):
        shown = np.where(kept[row][..., None], colors[predicted[row]], 0.0)
        panels = (shard["rgb"][row], colors[shard["label"][row]], colors[predicted[row]], shown)
        for ax, image, name in zip(axes[row], panels, titles, strict=True):
            ax.imshow(image, interpolation="nearest")
            ax.set_title(name, fontsize=9)
            ax.axis("off")
    pixels = np.bincount(
        np.concatenate([shard["label"].ravel(), predicted.ravel()]), minlength=len(colors)
    )
    classes = [int(c) for c in np.argsort(-pixels, kind="stable") if pixels[c] > 0]
    dropped = Patch(facecolor="black", label=f"dropped: confidence < {threshold}")
    sections = {
        "last column": [dropped],
        "classes (truth and prediction), most pixels first": class_handles(classes, limit=36),
    }
    side_legend(legend_ax, sections, anchor=(0.0, 1.0))
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=80, bbox_inches="tight")


def _run(cfg: DictConfig) -> None:
    options = check_options(cfg)
    try:
        segmenter = LearnedSegmenter(checkpoint=options["checkpoint"])
    except (ValueError, FileNotFoundError) as error:
        raise ConfigError(f"checkpoint: {error}") from None
    out = Path(options["out"])
    config = ImageSetConfig(
        split=options["split"],
        images=options["images"],
        width=options["width"],
        height=options["height"],
        shard_size=min(500, options["images"]),
        object_view_share=options["object_view_share"],
        seed=options["seed"],
    )
    collect_ground_truth_images(out / "images", config)
    data = GroundTruthImages(out / "images")
    records = evaluation_records(evaluate_segmenter(segmenter.net, data))
    with (out / "metrics.jsonl").open("w") as file:
        for record in records:
            line = json.dumps(
                {"checkpoint": options["checkpoint"], "images": options["images"], **record}
            )
            print(line)
            file.write(line + "\n")
    written = [out / "metrics.jsonl"]
    if options["show"]:
        written.append(out / "segmentation.png")
        miou = next(r["value"] for r in records if r["name"] == "miou_all")
        save_segmentation_figure(
            written[-1],
            data,
            segmenter,
            count=options["show"],
            threshold=options["threshold"],
            title=f"{options['checkpoint']} on {options['images']} {options['split']} images "
            f"(mIoU {miou:.3f}): the {options['show']} views with the most to segment",
        )
    _log.info("wrote %s", " and ".join(str(p) for p in written))


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry (see the module docstring).

    Args:
        argv: ``key=value`` overrides of ``configs/segmentation_eval.yaml``;
            ``None``: the command line (Hydra: ``--help`` lists the options).

    Returns:
        The exit status: 0 on success, 2 on a bad option or checkpoint.
    """
    return run_app("segmentation_eval", _run, argv)


if __name__ == "__main__":
    sys.exit(main())
