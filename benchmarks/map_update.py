"""Semantic voxel map: update time per frame and memory, versus a dense reference map.

Prints JSON lines ``{"bench": "map_update", "name", "value", "unit", ...}``:

- ``ms_per_frame``: :meth:`mass_rl.mapping.SemanticVoxelMap.update` on a
  224x224 frame (back-projection, Eq. 1, colour, counts; C = 66,
  ``torch.set_num_threads(1)``), the mean over a 250-step walkthrough;
- ``dense_ms_per_frame``: the same frames into :class:`DenseMap`, the
  official MaSS approach: a dense float32 ``[X, Y, Z, C]`` grid over the
  same 16 x 16 x 3.2 m at 0.05 m (320 x 320 x 64 voxels x 66 classes,
  1.73 GB, allocated once), updated per point with a one-hot
  gather / scatter moving average;
- ``speedup_vs_dense``: ``dense_ms_per_frame / ms_per_frame``;
- ``map_bytes``: :attr:`SemanticVoxelMap.nbytes` after the whole walkthrough,
  spare buffer capacity included; ``dense_map_bytes``: the dense grid's bytes;
  ``map_bytes_fraction``: their ratio;
- ``carve_ms_per_frame``: the update with ``carve_free_space=True``;
- ``top_down_ms``: one 0.25 m top-down query of the final map (the map
  Transform makes one per step);
- ``transform_fps_without_map`` and ``transform_fps_with_map``: steps per second
  of the torchrl ``RearrangeEnv`` (same resolution, privileged, random actions
  seeded per round) without and with ``ground_truth_map_transform()``, run at
  torch's default intra-op thread count (a user's script that never calls
  ``torch.set_num_threads``; the Transform scopes its own work to one thread);
  ``transform_fps_ratio``: with over without. Measured first, before the rest
  of the run sets one thread.

The walkthrough drives ``envs.RearrangeSim(width=224, height=224,
privileged=True)`` on the first val task with seeded random navigation
actions (moves, rotations, look up/down, never "done"); every walkthrough
observation is one frame, fed with the ground-truth segmentation
``obs["privileged"]["semantic"]`` as class index (confidence 1) and the RGB
image (ours only: the dense reference keeps no colour). Frames are rendered
before any timing. Both maps see the same frames in the same run, one
walkthrough each per round, who goes first flipping every round (load from
other processes on a shared machine then hits both alike over the rounds);
figures are medians over rounds. After the run the two maps are compared voxel by voxel
(``max_abs_diff_vs_dense``): they implement the same Eq. 1.

Usage::

    python benchmarks/map_update.py --quick   # under a minute (1 round)
    python benchmarks/map_update.py           # 5 rounds, about a minute and a half
"""

from __future__ import annotations

import os
import statistics
import time

import numpy as np
import torch
from _cli import recorder, run_main  # benchmarks/ is the script's folder
from torchrl.envs import TransformedEnv

from envs import CLASSES, RearrangeEnv, RearrangeSim, split_tasks
from mass_rl.mapping import SemanticVoxelMap, VoxelGrid, backproject_depth
from mass_rl.transforms import ground_truth_map_transform

BENCH = "map_update"
NAVIGATION = (
    "move_ahead",
    "move_left",
    "move_right",
    "move_back",
    "rotate_left",
    "rotate_right",
    "look_up",
    "look_down",
)
WARMUP = 10  # untimed frames before the first round (caches, allocator)
ENV_STEPS = {True: 60, False: 200}  # transform_fps steps per round, by --quick


class DenseMap:
    """The official MaSS map update on a dense grid, as the speed and memory reference.

    ``mass/nn/base_projection_layer.py`` keeps a dense float32 ``[X, Y, Z, C]``
    buffer and, per frame, gathers each point's voxel, blends it with the
    point's one-hot label, zeroes the touched voxels and scatter-adds the
    blends divided by the per-voxel hit count. With one voxel per point this
    is exactly Eq. 1 with ``v_geo`` = the mean one-hot of the voxel's pixels,
    the update :class:`SemanticVoxelMap` makes. Two simplifications favour
    this reference: nearest voxel instead of the official 8-corner splat (8x
    less scatter work), and the hit counts are reset only at the touched
    voxels instead of scattered into a fresh dense buffer every frame.

    Args:
        grid: the voxel grid.
        num_classes: C.
        epsilon: Eq. 1's factor.
        detection_threshold: pixels below it add no class mass.
        max_range: farthest planar depth used, metres.
    """

    def __init__(
        self,
        grid: VoxelGrid,
        num_classes: int,
        *,
        epsilon: float = 0.5,
        detection_threshold: float = 0.9,
        max_range: float = 10.0,
    ):
        self.grid, self.num_classes = grid, num_classes
        self.epsilon, self.threshold, self.max_range = epsilon, detection_threshold, max_range
        self.data = torch.zeros(grid.num_cells, num_classes)
        self.hits = torch.zeros(grid.num_cells)

    @property
    def nbytes(self) -> int:
        """Bytes of the dense class grid (the hit-count buffer is not counted)."""
        return self.data.numel() * self.data.element_size()

    def clear(self) -> None:
        self.data.zero_()

    def update(self, depth, intrinsics, pose, *, class_index, confidence=None) -> None:
        """One frame: per-point gather, one-hot blend, zero, scatter-add (Eq. 1)."""
        eps, grid = self.epsilon, self.grid
        out = backproject_depth(depth, intrinsics, pose, grid=grid, max_range=self.max_range)
        voxel = grid.ravel(grid.world_to_index(out.points))
        cls = class_index.reshape(-1)[out.pixels]
        conf = torch.ones(len(cls)) if confidence is None else confidence.reshape(-1)[out.pixels]
        weight = (conf * (conf >= self.threshold) * (cls >= 0)).unsqueeze(1)
        one_hot = torch.zeros(len(cls), self.num_classes).scatter_(
            1, cls.clamp(min=0)[:, None], weight
        )
        self.hits.index_fill_(0, voxel, 0.0).index_add_(0, voxel, torch.ones(len(voxel)))
        blend = self.data.index_select(0, voxel).mul_(eps).add_(one_hot, alpha=1 - eps)
        self.data.index_fill_(0, voxel, 0.0)
        self.data.index_add_(0, voxel, blend.div_(self.hits[voxel, None]))


def walkthrough(*, seed: int, width: int, height: int) -> list[dict]:
    """The walkthrough frames of the first val task under seeded random navigation."""
    rng = np.random.default_rng(seed)
    sim = RearrangeSim(width=width, height=height, privileged=True)
    try:
        obs = sim.reset(split_tasks("val")[0].make())
        frames = []
        while True:
            frames.append(
                {
                    "depth": torch.from_numpy(obs["depth"]),
                    "intrinsics": torch.from_numpy(obs["intrinsics"]),
                    "pose": torch.from_numpy(obs["pose"]),
                    "class_index": torch.from_numpy(obs["privileged"]["semantic"]),
                    "rgb": torch.from_numpy(obs["rgb"]),
                }
            )
            obs, _, _, info = sim.step(NAVIGATION[int(rng.integers(len(NAVIGATION)))])
            if info["phase_done"]:  # that obs is the unshuffle's first
                return frames
    finally:
        sim.close()


def _update_ours(vmap: SemanticVoxelMap, f: dict) -> None:
    vmap.update(f["depth"], f["intrinsics"], f["pose"], class_index=f["class_index"], rgb=f["rgb"])


def _update_dense(dense: DenseMap, f: dict) -> None:
    dense.update(f["depth"], f["intrinsics"], f["pose"], class_index=f["class_index"])


def _seconds(update, target, frames: list[dict]) -> float:
    start = time.perf_counter()
    for f in frames:
        update(target, f)
    return time.perf_counter() - start


def _round(
    frames: list[dict], dense: DenseMap, *, ours_first: bool
) -> tuple[float, float, SemanticVoxelMap]:
    """One walkthrough into each of two fresh maps, one after the other.

    Each map runs the whole walkthrough uninterrupted (taking turns by
    chunks of frames let the dense map's 13 MB temporaries evict ours from
    the caches, costing it about 15%); who goes first flips every round.
    Returns ms per frame of ours and of the dense map, and our map.
    """
    vmap = SemanticVoxelMap(num_classes=len(CLASSES))
    dense.clear()
    if not ours_first:
        reference = _seconds(_update_dense, dense, frames)
    ours = _seconds(_update_ours, vmap, frames)
    if ours_first:
        reference = _seconds(_update_dense, dense, frames)
    return ours / len(frames) * 1e3, reference / len(frames) * 1e3, vmap


def _max_abs_diff(vmap: SemanticVoxelMap, dense: DenseMap) -> tuple[float, float]:
    """Largest per-voxel difference on the sparse map's voxels, and the dense mass elsewhere."""
    keys = vmap.keys
    diff = (dense.data[keys] - vmap.probs).abs().max().item()
    total = dense.data.sum(dtype=torch.float64).item()
    elsewhere = total - dense.data[keys].sum(dtype=torch.float64).item()
    return diff, abs(elsewhere)


def _top_down_ms(vmap: SemanticVoxelMap, repeats: int = 20) -> float:
    """Milliseconds of one 0.25 m top-down query of the full walkthrough map (what the
    map Transform writes every step)."""
    start = time.perf_counter()
    for _ in range(repeats):
        vmap.top_down(cell_size=0.25)
    return (time.perf_counter() - start) / repeats * 1e3


def _env_fps(env, *, steps: int, seed: int) -> float:
    """Steps per second of ``env`` over a seeded random rollout (resets included)."""
    torch.manual_seed(seed)
    env.set_seed(seed)
    start = time.perf_counter()
    env.rollout(steps, break_when_any_done=False)
    return steps / (time.perf_counter() - start)


def transform_fps(*, quick: bool, seed: int, width: int, height: int) -> dict[str, list[float]]:
    """Env steps per second without and with the map Transform, per round, alternating.

    Runs at whatever thread count torch has (the caller's default): that is the point.
    """
    task = split_tasks("val")[0]
    plain = RearrangeEnv(tasks=[task], width=width, height=height, privileged=True)
    mapped = TransformedEnv(
        RearrangeEnv(tasks=[task], width=width, height=height, privileged=True),
        ground_truth_map_transform(),
    )
    fps: dict[str, list[float]] = {"without_map": [], "with_map": []}
    try:
        for env in (plain, mapped):  # warm-up: the first frames load kernels and caches
            _env_fps(env, steps=WARMUP, seed=seed)
        for r in range(1 if quick else 5):
            order = [("without_map", plain), ("with_map", mapped)]
            for name, env in order if r % 2 == 0 else order[::-1]:
                fps[name].append(_env_fps(env, steps=ENV_STEPS[quick], seed=seed + r))
    finally:
        plain.close()
        mapped.close()
    return fps


def run(*, quick: bool, seed: int, width: int, height: int) -> list[dict]:
    """Render the walkthrough, time both maps on it, and return the JSON records.

    Args:
        quick: one round (else five), for a run under a minute.
        seed: seeds the navigation actions.
        width: image width in pixels.
        height: image height in pixels.

    Returns:
        One dict per figure, ready for ``json.dumps``.

    Examples:
        >>> records = run(quick=True, seed=0, width=224, height=224)  # doctest: +SKIP
        >>> [r["name"] for r in records][:3]  # doctest: +SKIP
        ['ms_per_frame', 'dense_ms_per_frame', 'speedup_vs_dense']
    """
    default_threads = torch.get_num_threads()
    env_fps = transform_fps(quick=quick, seed=seed, width=width, height=height)
    torch.set_num_threads(1)
    rounds = 1 if quick else 5
    frames = walkthrough(seed=seed, width=width, height=height)
    dense = DenseMap(VoxelGrid(), len(CLASSES))
    _round(frames[:WARMUP], dense, ours_first=True)
    ours_ms, dense_ms = [], []
    for r in range(rounds):
        ours, reference, vmap = _round(frames, dense, ours_first=r % 2 == 0)
        ours_ms.append(ours)
        dense_ms.append(reference)
    diff, elsewhere = _max_abs_diff(vmap, dense)
    carve_ms = []
    for _ in range(rounds):
        carving = SemanticVoxelMap(num_classes=len(CLASSES), carve_free_space=True)
        carve_ms.append(_seconds(_update_ours, carving, frames) / len(frames) * 1e3)
    query_ms = _top_down_ms(vmap)
    ours, reference = statistics.median(ours_ms), statistics.median(dense_ms)
    common = {
        "resolution": f"{width}x{height}",
        "threads": torch.get_num_threads(),
        "cpus": os.cpu_count(),
        "classes": len(CLASSES),
        "frames": len(frames),
        "task": str(split_tasks("val")[0]),
        "rounds": rounds,
        "quick": quick,
        "seed": seed,
    }

    record = recorder(BENCH, common)

    return [
        record(
            "ms_per_frame",
            round(ours, 3),
            "ms",
            per_round=[round(v, 3) for v in ours_ms],
            best_round=round(min(ours_ms), 3),
        ),
        record(
            "dense_ms_per_frame",
            round(reference, 3),
            "ms",
            per_round=[round(v, 3) for v in dense_ms],
            best_round=round(min(dense_ms), 3),
        ),
        record(
            "speedup_vs_dense",
            round(reference / ours, 2),
            "ratio",
            per_round=[round(d / o, 2) for d, o in zip(dense_ms, ours_ms, strict=True)],
            max_abs_diff_vs_dense=round(diff, 6),
            dense_mass_outside_sparse_voxels=round(elsewhere, 6),
        ),
        record("map_bytes", vmap.nbytes, "bytes", num_voxels=vmap.num_voxels, dtype="float16"),
        record("dense_map_bytes", dense.nbytes, "bytes", shape=[*dense.grid.shape, len(CLASSES)]),
        record("map_bytes_fraction", round(vmap.nbytes / dense.nbytes, 6), "ratio"),
        record("top_down_ms", round(query_ms, 3), "ms", cell_size=0.25),
        record(
            "carve_ms_per_frame",
            round(statistics.median(carve_ms), 3),
            "ms",
            per_round=[round(v, 3) for v in carve_ms],
        ),
        *_fps_records(record, env_fps, threads=default_threads),
    ]


def _fps_records(record, fps: dict[str, list[float]], *, threads: int) -> list[dict]:
    """The ``transform_fps`` lines: medians over rounds, at the default thread count."""
    median = {name: statistics.median(values) for name, values in fps.items()}
    return [
        *(
            record(
                f"transform_fps_{name}",
                round(median[name], 2),
                "steps/s",
                per_round=[round(v, 2) for v in values],
                torch_threads=threads,
            )
            for name, values in fps.items()
        ),
        record(
            "transform_fps_ratio",
            round(median["with_map"] / median["without_map"], 3),
            "ratio",
            torch_threads=threads,
        ),
    ]


if __name__ == "__main__":
    run_main(
        run,
        description=__doc__.splitlines()[0],
        quick_help="one round, under a minute",
        seed_help="seed of the navigation actions",
    )
