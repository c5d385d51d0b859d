"""Evaluate a segmentation checkpoint on val images, and draw what it sees.

Run it as a module with ``key=value`` arguments::

    python -m mass_rl.evaluation.segmentation checkpoint=checkpoints/segmenter.pt images=500

It renders ``images`` ground-truth images of the ``split`` (the same view
sampler as training, :class:`~mass_rl.perception.images.ImageSetConfig`, with
its own seed; kept in ``out/images`` and reused by a rerun), evaluates the
checkpoint on them and prints JSON lines: ``miou_all``, ``miou_pickupable``,
``pixel_accuracy``, one ``iou`` line per class, and one ``threshold_sweep``
line per confidence threshold (precision and recall of the pixels kept). The
same lines go to ``out/metrics.jsonl``; ``out/segmentation.png`` shows RGB,
ground truth, prediction and the prediction kept at the detection threshold
for the ``show`` views with the most non-structure pixels.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from envs.show import class_colors
from envs.tasks import SPLITS
from mass_rl.perception.images import GroundTruthImages, ImageSetConfig, collect_ground_truth_images
from mass_rl.perception.learned import LearnedSegmenter
from mass_rl.perception.training import evaluate_segmenter

__all__ = ["evaluation_records", "main", "parse_args", "save_segmentation_figure"]

DEFAULTS = {
    "checkpoint": "checkpoints/segmenter.pt",
    "split": "val",
    "images": 500,
    "width": 224,
    "height": 224,
    "seed": 1000,
    "object_view_share": 0.5,
    "show": 4,
    "threshold": 0.9,
    "out": "outputs/segmentation_eval",
}


def parse_args(argv: Sequence[str]) -> dict:
    """Parse ``key=value`` arguments; the keys and defaults are those of ``DEFAULTS``.

    Raises:
        ValueError: for a malformed argument, an unknown key or a bad value.

    Examples:
        >>> parse_args(["images=20"])["images"], parse_args([])["split"]
        (20, 'val')
    """
    args = dict(DEFAULTS)
    for arg in argv:
        key, sep, value = arg.partition("=")
        if not sep or key not in DEFAULTS:
            raise ValueError(
                f"arguments are key=value with key in {', '.join(DEFAULTS)}; got {arg!r}"
            )
        try:
            args[key] = type(DEFAULTS[key])(value)
        except ValueError:
            raise ValueError(
                f"{key} must be a {type(DEFAULTS[key]).__name__}, got {value!r}"
            ) from None
    if args["split"] not in SPLITS:
        raise ValueError(f"split must be one of {', '.join(SPLITS)}, got {args['split']!r}")
    if min(args["images"], args["width"], args["height"]) < 1 or args["show"] < 0:
        raise ValueError("images, width and height must be >= 1 and show >= 0")
    if not 0 <= args["threshold"] <= 1:
        raise ValueError(f"threshold must be in [0, 1], got {args['threshold']}")
    return args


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
) -> None:
    """RGB, ground truth, prediction and the prediction kept at ``threshold`` (black: dropped),
    one row per image, for the ``count`` views of the first shard with most to segment."""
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
    fig = Figure(figsize=(12, 3 * count))
    FigureCanvasAgg(fig)
    axes = fig.subplots(count, 4, squeeze=False)
    for row in range(count):
        predicted = colors[seg.class_index[row].numpy()]
        kept = np.where((seg.confidence[row] >= threshold).numpy()[..., None], predicted, 0.0)
        panels = (shard["rgb"][row], colors[shard["label"][row]], predicted, kept)
        titles = ("RGB", "ground truth", "prediction", f"kept at confidence >= {threshold}")
        for ax, image, title in zip(axes[row], panels, titles, strict=True):
            ax.imshow(image, interpolation="nearest")
            ax.set_title(title, fontsize=9)
            ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=80)


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry (see the module docstring); 0 on success, 2 on bad arguments."""
    try:
        args = parse_args(sys.argv[1:] if argv is None else argv)
        segmenter = LearnedSegmenter(checkpoint=args["checkpoint"])
    except (ValueError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    out = Path(args["out"])
    config = ImageSetConfig(
        split=args["split"],
        images=args["images"],
        width=args["width"],
        height=args["height"],
        shard_size=min(500, args["images"]),
        object_view_share=args["object_view_share"],
        seed=args["seed"],
    )
    collect_ground_truth_images(out / "images", config)
    data = GroundTruthImages(out / "images")
    records = evaluation_records(evaluate_segmenter(segmenter.net, data))
    with (out / "metrics.jsonl").open("w") as file:
        for record in records:
            line = json.dumps(
                {"checkpoint": args["checkpoint"], "images": args["images"], **record}
            )
            print(line)
            file.write(line + "\n")
    save_segmentation_figure(
        out / "segmentation.png", data, segmenter, count=args["show"], threshold=args["threshold"]
    )
    print(f"wrote {out / 'metrics.jsonl'} and {out / 'segmentation.png'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
