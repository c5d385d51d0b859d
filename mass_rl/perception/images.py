"""Images with ground-truth segmentation from benchmark scenes, for training the segmenter.

:func:`collect_ground_truth_images` renders views at random reachable cells,
headings, pitches and crouch states of random tasks of a split, half in the
goal layout and half in the shuffled one, and stores them in compressed
shards (uint8 RGB, float16 depth, uint8 class labels, and per image the
camera's float32 ``pose`` ``(x, y, z, yaw, pitch)``, world frame, z = camera
height, and ``intrinsics``). Collection resumes:
finished shards are kept, and each shard is drawn from its own seed, so an
interrupted run ends with exactly the images of an uninterrupted one. Every
image is one simulator render and is paid from the sample budget.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset
from tqdm.auto import tqdm

from envs import RearrangeSim
from envs.sim.world import AgentPose
from envs.tasks import SPLITS, split_tasks
from mass_rl.budget import SimStepBudget

__all__ = ["GroundTruthImages", "ImageSetConfig", "collect_ground_truth_images"]

MANIFEST = "manifest.json"
STANDING_SHARE = 0.7  # RoomR agents mostly stand


@dataclass(frozen=True)
class ImageSetConfig:
    """What to collect.

    Args:
        split: the split whose scenes are rendered (``train`` for training).
        images: how many images in all.
        width: image width in pixels.
        height: image height in pixels.
        shard_size: images per shard file.
        views_per_task: consecutive images from one task (a scene load is costly).
        object_view_share: the share of views drawn among the poses from which
            a random pickupable object is visible within reach (RoomR's
            "visible": 1.5 m); the rest are uniform over reachable poses. Small
            objects cover about 1% of uniform views' pixels, so without these
            views the model barely sees them, while the agent looks at objects
            from near when it picks them up or checks its map.
        seed: seeds every choice.

    Raises:
        ValueError: for an unknown split or a non-positive count.
    """

    split: str = "train"
    images: int = 10_000
    width: int = 224
    height: int = 224
    shard_size: int = 500
    views_per_task: int = 20
    object_view_share: float = 0.5
    seed: int = 0

    def __post_init__(self):
        if self.split not in SPLITS:
            raise ValueError(f"unknown split {self.split!r}; valid: {', '.join(SPLITS)}")
        for name in ("images", "width", "height", "shard_size", "views_per_task"):
            if int(getattr(self, name)) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if not 0.0 <= float(self.object_view_share) <= 1.0:
            raise ValueError(f"object_view_share must be in [0, 1], got {self.object_view_share!r}")

    @property
    def num_shards(self) -> int:
        return math.ceil(self.images / self.shard_size)

    def shard_images(self, index: int) -> int:
        """Images in shard ``index`` (the last one may be short)."""
        return min(self.shard_size, self.images - index * self.shard_size)


def collect_ground_truth_images(
    out: Path | str,
    config: ImageSetConfig,
    *,
    budget: SimStepBudget | None = None,
    progress: bool = True,
) -> list[Path]:
    """Render ``config``'s images into ``out`` (resuming what is there); the shard paths.

    Args:
        out: the folder (created); it holds ``manifest.json`` and ``shard_*.npz``.
        config: what to collect; must match the folder's manifest when resuming.
        budget: keyword-only; charged one step per image, those already on
            disk included (they were rendered by the run being resumed).
        progress: keyword-only; show a progress bar.

    Returns:
        The shard paths, in order.

    Raises:
        ValueError: when ``out`` holds images of another configuration.
        mass_rl.budget.BudgetExceededError: when the budget runs out (finished
            shards stay on disk; rerun with a larger budget to go on).
    """
    out = Path(out)
    _check_manifest(out, config)
    paths = [out / f"shard_{k:05d}.npz" for k in range(config.num_shards)]
    done = [path.is_file() for path in paths]
    if budget is not None:
        budget.spend(sum(config.shard_images(k) for k, d in enumerate(done) if d))
    missing = [k for k, d in enumerate(done) if not d]
    bar = tqdm(
        total=config.images,
        initial=config.images - sum(map(config.shard_images, missing)),
        desc="segmentation images",
        unit="img",
        disable=not progress,
    )
    sim = RearrangeSim(width=config.width, height=config.height)
    try:
        for k in missing:
            arrays = _render_ground_truth_shard(sim, config, k, budget=budget, bar=bar)
            _save_atomically(paths[k], arrays)
    finally:
        sim.close()
        bar.close()
    return paths


def _check_manifest(out: Path, config: ImageSetConfig) -> None:
    out.mkdir(parents=True, exist_ok=True)
    manifest = out / MANIFEST
    wanted = asdict(config)
    if manifest.is_file():
        found = json.loads(manifest.read_text())
        if found != wanted:
            raise ValueError(
                f"{out} holds images of another configuration ({found}); "
                f"use another folder for {wanted}"
            )
    else:
        manifest.write_text(json.dumps(wanted, indent=2))


def _render_ground_truth_shard(
    sim: RearrangeSim, config: ImageSetConfig, index: int, *, budget, bar
) -> dict[str, np.ndarray]:
    """One shard's images, drawn from the seed ``(config.seed, index)``."""
    rng = np.random.default_rng([config.seed, index])
    keys = split_tasks(config.split)
    n, h, w = config.shard_images(index), config.height, config.width
    arrays = {
        "rgb": np.empty((n, h, w, 3), np.uint8),
        "depth": np.empty((n, h, w), np.float16),
        "label": np.empty((n, h, w), np.uint8),
        "pose": np.empty((n, 5), np.float32),
        "intrinsics": np.repeat(sim.camera.intrinsics()[None].astype(np.float32), n, 0),
    }
    world = sim.world
    reachable = None
    for i in range(n):
        if i % config.views_per_task == 0:
            reachable = _load_ground_truth_state(
                world, keys[int(rng.integers(len(keys)))].make(), rng
            )
        pose = None
        if rng.random() < config.object_view_share:
            pose = _object_view(world, reachable, rng)
        if pose is None:
            pose = _uniform_view(reachable, rng)
        if budget is not None:
            budget.spend(1)
        rgb, depth, seg = world.render(pose)
        arrays["rgb"][i], arrays["depth"][i] = rgb, depth
        arrays["label"][i] = world.built.class_lut[seg + 1]
        arrays["pose"][i] = (*pose.eye(), pose.yaw, pose.pitch)
        bar.update(1)
    return arrays


def _load_ground_truth_state(world, task, rng: np.random.Generator) -> np.ndarray:
    """Load ``task``'s scene in its goal or shuffled layout; the bool grid of reachable cells."""
    world.load(task.scene)
    if rng.random() < 0.5:
        world.set_state(task.start_placements, task.start_openness)
    else:
        world.set_state(task.goal_placements, task.goal_openness)
    return world.reachable(*task.start_cell)


def _uniform_view(reachable: np.ndarray, rng: np.random.Generator) -> AgentPose:
    cells = np.argwhere(reachable)
    i_cell, j_cell = cells[int(rng.integers(len(cells)))]
    return AgentPose(
        int(i_cell),
        int(j_cell),
        int(rng.integers(4)),
        int(rng.integers(4)),
        bool(rng.random() < STANDING_SHARE),
    )


def _object_view(world, reachable: np.ndarray, rng: np.random.Generator) -> AgentPose | None:
    """A random pose from which a random pickupable is visible within reach (None if none)."""
    k = int(rng.integers(len(world.placements)))
    poses = world.interactable_poses(
        world.sample_points(k), reachable, target=world.body_of_object(k)
    )
    return poses[int(rng.integers(len(poses)))] if poses else None


def _save_atomically(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write then rename, so a crash never leaves a half shard that looks finished."""
    partial = path.with_name(path.name + ".partial.npz")
    np.savez_compressed(partial, **arrays)
    os.replace(partial, path)


class GroundTruthImages(Dataset):
    """The collected images as a torch ``Dataset`` of dicts (the shard keys, one image each).

    Args:
        folder: a folder written by :func:`collect_ground_truth_images`.

    Raises:
        FileNotFoundError: when the folder has no manifest or misses shards.

    Examples:
        >>> data = GroundTruthImages("outputs/segmentation/images")  # doctest: +SKIP
        >>> data[0]["rgb"].shape  # doctest: +SKIP
        torch.Size([224, 224, 3])
    """

    def __init__(self, folder: Path | str):
        folder = Path(folder)
        manifest = folder / MANIFEST
        if not manifest.is_file():
            raise FileNotFoundError(f"{folder} has no {MANIFEST}; collect the images first")
        self.config = ImageSetConfig(**json.loads(manifest.read_text()))
        self.paths = [folder / f"shard_{k:05d}.npz" for k in range(self.config.num_shards)]
        missing = [p.name for p in self.paths if not p.is_file()]
        if missing:
            raise FileNotFoundError(f"{folder} misses {len(missing)} shards, e.g. {missing[0]}")
        self._cached: tuple[int, dict[str, np.ndarray]] | None = None

    def shard(self, index: int) -> dict[str, np.ndarray]:
        """The arrays of shard ``index`` (``rgb``, ``depth``, ``label``, ``pose``,
        ``intrinsics``); the last one is cached."""
        if self._cached is None or self._cached[0] != index:
            with np.load(self.paths[index]) as data:
                self._cached = (index, {key: data[key] for key in data.files})
        return self._cached[1]

    def __len__(self) -> int:
        return self.config.images

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        if not 0 <= index < len(self):
            raise IndexError(f"index {index} is outside the {len(self)} images")
        shard, row = divmod(index, self.config.shard_size)
        return {key: torch.from_numpy(a[row]) for key, a in self.shard(shard).items()}
