"""Learned segmentation: inference time per frame versus the simulator's render time.

Prints JSON lines ``{"bench": "perception", "name", "value", "unit", ...}``:

- ``infer_ms_per_frame``: :class:`mass_rl.perception.LearnedSegmenter` on one
  224x224 RGB-D frame (``torch.set_num_threads(1)``, inference mode): pixel
  heights, input preparation, the network, softmax, argmax and the guided
  upsampling of class index and confidence to full resolution, i.e. what the
  segmentation Transform pays;
- ``render_ms_per_frame``: one render of the same frames' poses by the
  simulator (``World.render``: RGB, depth and segmentation, TinyRenderer);
- ``infer_over_render``: their ratio (goal <= 1).

The frames are views of the first val tasks at seeded random reachable poses.
Each round times all frames' renders, then all frames' inference, and the
medians over rounds are reported (a shared machine's load then hits both
alike). The checkpoint is ``checkpoints/segmenter.pt`` (shipped), or the
architecture of the default config with random weights when
``--checkpoint random`` is given (the time does not depend on the weights).

Usage::

    python benchmarks/perception.py --quick   # under a minute
    python benchmarks/perception.py           # 5 rounds of 40 frames
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import numpy as np
import torch
from _cli import recorder, run_main  # benchmarks/ is the script's folder

from envs import RearrangeSim, split_tasks
from envs.sim.world import AgentPose
from mass_rl.perception import LearnedSegmenter
from mass_rl.perception.learned import save_checkpoint
from mass_rl.perception.model import SegmentationNet

BENCH = "perception"
DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[1] / "checkpoints" / "segmenter.pt"


def _poses(sim: RearrangeSim, count: int, rng: np.random.Generator) -> list[tuple]:
    """``(task, pose)`` pairs: ``count`` random reachable views over the first val tasks."""
    views = []
    for key in split_tasks("val")[:4]:
        task = key.make()
        sim.world.load(task.scene)
        sim.world.set_state(task.start_placements, task.start_openness)
        cells = np.argwhere(sim.world.reachable(*task.start_cell))
        for _ in range(count // 4):
            i, j = cells[int(rng.integers(len(cells)))]
            views.append((task, AgentPose(int(i), int(j), int(rng.integers(4)), 1, True)))
    return views


def _render_seconds(sim: RearrangeSim, views: list[tuple]) -> tuple[float, list]:
    """Seconds per render (scene loads excluded) and the rendered frames."""
    frames, spent, loaded = [], 0.0, None
    for task, pose in views:
        if task is not loaded:
            sim.world.load(task.scene)
            sim.world.set_state(task.start_placements, task.start_openness)
            loaded = task
        start = time.perf_counter()
        rgb, depth, _ = sim.world.render(pose)
        spent += time.perf_counter() - start
        camera = torch.tensor([*pose.eye(), pose.yaw, pose.pitch], dtype=torch.float32)
        k = torch.from_numpy(sim.camera.intrinsics()).float()
        frames.append((torch.from_numpy(rgb), torch.from_numpy(depth), k, camera))
    return spent / len(views), frames


def _infer_seconds(segmenter: LearnedSegmenter, frames: list) -> float:
    start = time.perf_counter()
    for frame in frames:
        segmenter(*frame)
    return (time.perf_counter() - start) / len(frames)


def _segmenter(checkpoint: str) -> LearnedSegmenter:
    if checkpoint != "random":
        return LearnedSegmenter(checkpoint=checkpoint)
    path = Path(os.environ.get("TMPDIR", "/tmp")) / "mass_rl_random_segmenter.pt"
    save_checkpoint(path, SegmentationNet())
    return LearnedSegmenter(checkpoint=path)


def run(
    *, quick: bool, seed: int, width: int, height: int, checkpoint: str = str(DEFAULT_CHECKPOINT)
) -> list[dict]:
    """Render frames, time rendering and inference on them, and return the JSON records.

    Args:
        quick: 2 rounds of 20 frames (else 5 of 40).
        seed: seeds the poses.
        width: image width in pixels.
        height: image height in pixels.
        checkpoint: the segmenter file, or ``"random"`` for untrained weights.

    Returns:
        One dict per figure, ready for ``json.dumps``.
    """
    torch.set_num_threads(1)
    rounds, count = (2, 20) if quick else (5, 40)
    segmenter = _segmenter(checkpoint)
    sim = RearrangeSim(width=width, height=height)
    try:
        views = _poses(sim, count, np.random.default_rng(seed))
        _render_seconds(sim, views[:4])  # warm-up
        render, infer = [], []
        for _ in range(rounds):
            seconds, frames = _render_seconds(sim, views)
            render.append(seconds * 1e3)
            with torch.inference_mode():
                _infer_seconds(segmenter, frames[:2])  # warm-up
                infer.append(_infer_seconds(segmenter, frames) * 1e3)
    finally:
        sim.close()
    common = {
        "resolution": f"{width}x{height}",
        "threads": torch.get_num_threads(),
        "cpus": os.cpu_count(),
        "frames": len(views),
        "rounds": rounds,
        "quick": quick,
        "seed": seed,
        "checkpoint": Path(checkpoint).name,
    }

    record = recorder(BENCH, common, digits=3)

    ratios = [i / r for i, r in zip(infer, render, strict=True)]
    return [
        record("infer_ms_per_frame", statistics.median(infer), "ms", per_round=infer),
        record("render_ms_per_frame", statistics.median(render), "ms", per_round=render),
        record("infer_over_render", statistics.median(ratios), "ratio", per_round=ratios),
    ]


if __name__ == "__main__":
    options = argparse.ArgumentParser(add_help=False)
    options.add_argument("--checkpoint", default=str(DEFAULT_CHECKPOINT))
    known, rest = options.parse_known_args()
    run_main(
        lambda **kw: run(**kw, checkpoint=known.checkpoint),
        description=__doc__.splitlines()[0]
        + " Also: --checkpoint PATH|random (default checkpoints/segmenter.pt).",
        quick_help="2 rounds of 20 frames (under a minute)",
        seed_help="seeds the views' poses",
        argv=rest,
    )
