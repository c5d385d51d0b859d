"""Ground-truth segmentation images: deterministic, resumable, budgeted, readable."""

from __future__ import annotations

import numpy as np
import pytest

from envs import CLASSES
from mass_rl.budget import BudgetExceededError, SimStepBudget
from mass_rl.perception.images import GroundTruthImages, ImageSetConfig, collect_ground_truth_images

CONFIG = ImageSetConfig(images=6, width=24, height=20, shard_size=4, views_per_task=3, seed=5)


def _arrays(paths) -> list[dict[str, np.ndarray]]:
    out = []
    for path in paths:
        with np.load(path) as data:
            out.append({key: data[key] for key in data.files})
    return out


def test_same_seed_same_images_and_labels_in_range(tmp_path):
    a = _arrays(collect_ground_truth_images(tmp_path / "a", CONFIG, progress=False))
    b = _arrays(collect_ground_truth_images(tmp_path / "b", CONFIG, progress=False))
    assert [len(s["rgb"]) for s in a] == [4, 2]
    for x, y in zip(a, b, strict=True):
        for key in ("rgb", "depth", "label"):
            np.testing.assert_array_equal(x[key], y[key])
    labels = np.concatenate([s["label"] for s in a])
    assert labels.dtype == np.uint8 and labels.max() < len(CLASSES)
    assert len(np.unique(labels)) > 2, "views show several classes"
    assert a[0]["depth"].dtype == np.float16 and a[0]["rgb"].shape == (4, 20, 24, 3)


def test_resume_after_a_crash_gives_the_same_images(tmp_path):
    full = _arrays(collect_ground_truth_images(tmp_path / "full", CONFIG, progress=False))
    budget = SimStepBudget(5)
    with pytest.raises(BudgetExceededError):
        collect_ground_truth_images(tmp_path / "cut", CONFIG, budget=budget, progress=False)
    assert (tmp_path / "cut" / "shard_00000.npz").is_file()
    assert not (tmp_path / "cut" / "shard_00001.npz").exists()
    budget = SimStepBudget(100)
    paths = collect_ground_truth_images(tmp_path / "cut", CONFIG, budget=budget, progress=False)
    assert budget.used == CONFIG.images, "images on disk count toward the budget"
    for x, y in zip(full, _arrays(paths), strict=True):
        np.testing.assert_array_equal(x["label"], y["label"])


def test_other_config_in_the_same_folder_is_refused(tmp_path):
    collect_ground_truth_images(tmp_path, CONFIG, progress=False)
    with pytest.raises(ValueError, match="another configuration"):
        collect_ground_truth_images(
            tmp_path,
            ImageSetConfig(images=6, width=24, height=20, shard_size=4, views_per_task=3, seed=6),
            progress=False,
        )


def test_dataset_reads_what_was_written(tmp_path):
    paths = collect_ground_truth_images(tmp_path, CONFIG, progress=False)
    data = GroundTruthImages(tmp_path)
    assert len(data) == 6
    item = data[5]
    stored = _arrays(paths)[1]
    for key in ("rgb", "depth", "label", "pose", "intrinsics"):
        np.testing.assert_array_equal(item[key].numpy(), stored[key][1])
    assert item["pose"].shape == (5,) and item["intrinsics"].shape == (3, 3)
    with pytest.raises(IndexError):
        data[6]
    with pytest.raises(FileNotFoundError, match="manifest"):
        GroundTruthImages(tmp_path / "nothing")


@pytest.mark.parametrize(("field", "value"), [("split", "dev"), ("images", 0), ("width", -1)])
def test_bad_config(field, value):
    with pytest.raises(ValueError, match=field if field != "split" else "valid"):
        ImageSetConfig(**{field: value})


def test_budget_rules():
    budget = SimStepBudget(10, used=4)
    budget.spend(6)
    assert budget.remaining == 0
    with pytest.raises(BudgetExceededError, match="budget of 10"):
        budget.spend(1)
    with pytest.raises(ValueError):
        SimStepBudget(3, used=4)
