"""Checkpoints (safe loading, clear errors), LearnedSegmenter, metrics and a tiny training run."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from envs import CLASSES
from envs.classes import CLASS_INDEX
from mass_rl.budget import SimStepBudget
from mass_rl.perception import training
from mass_rl.perception.images import GroundTruthImages, ImageSetConfig, collect_ground_truth_images
from mass_rl.perception.learned import (
    CheckpointError,
    LearnedSegmenter,
    load_checkpoint,
    save_checkpoint,
)
from mass_rl.perception.metrics import ConfusionMatrix, ThresholdSweep
from mass_rl.perception.model import SegmentationNet, pixel_heights
from mass_rl.perception.training import train_segmentation

TINY = {
    "seed": 0,
    "train_images": {"images": 10, "width": 24, "height": 24, "shard_size": 4, "views_per_task": 4},
    "val_images": {"images": 4, "width": 24, "height": 24, "shard_size": 4, "views_per_task": 4},
    "widths": [4, 4, 4, 4],
    "head_width": 4,
    "steps": 6,
    "batch_size": 3,
    "crop": 16,
    "object_crop_share": 0.7,
    "checkpoint_every": 2,
    "lr": 1e-2,
    "weight_decay": 0.0,
}


def test_checkpoint_round_trip_and_segmenter(tmp_path):
    net = SegmentationNet(widths=(4, 4, 4, 4), head_width=4)
    save_checkpoint(tmp_path / "s.pt", net, epoch=3)
    loaded, extra = load_checkpoint(tmp_path / "s.pt")
    assert extra["epoch"] == 3 and not loaded.training
    for a, b in zip(net.state_dict().values(), loaded.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    seg = LearnedSegmenter(checkpoint=tmp_path / "s.pt")
    k = torch.tensor([[10.0, 0, 10], [0, 10, 8], [0, 0, 1]]).expand(2, 3, 3)
    pose = torch.tensor([0.0, 0, 1.5, 0, 0]).expand(2, 5)
    out = seg(torch.zeros(2, 16, 20, 3, dtype=torch.uint8), torch.ones(2, 16, 20), k, pose)
    assert out.class_index.shape == (2, 16, 20) and out.class_index.max() < len(CLASSES)
    assert torch.all((out.confidence > 0) & (out.confidence <= 1))
    with pytest.raises(ValueError, match="rgb must be"):
        seg(torch.zeros(16, 20, 3, dtype=torch.uint8), torch.ones(16, 21), k[0], pose[0])
    with pytest.raises(ValueError, match="intrinsics must be"):
        seg(torch.zeros(16, 20, 3, dtype=torch.uint8), torch.ones(16, 20), k, pose[0])


def test_a_checkpoint_from_before_context_blocks_and_pooling_loads_without_them(tmp_path):
    net = SegmentationNet(widths=(4, 4, 4, 4), head_width=4)
    save_checkpoint(tmp_path / "s.pt", net)
    data = torch.load(tmp_path / "s.pt", weights_only=True)
    del data["context_blocks"], data["image_pooling"]
    torch.save(data, tmp_path / "old.pt")
    loaded, _ = load_checkpoint(tmp_path / "old.pt")
    assert loaded.context_blocks == 0 and len(loaded.context) == 0
    assert not loaded.image_pooling and loaded.pooling is None


def test_bad_checkpoints_give_clear_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not a readable"):
        load_checkpoint(tmp_path / "junk.pt")
    torch.save({"format": "other"}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not a mass-rl"):
        load_checkpoint(tmp_path / "other.pt")
    save_checkpoint(tmp_path / "small.pt", SegmentationNet(num_classes=5, widths=(4, 4, 4, 4)))
    with pytest.raises(CheckpointError, match="another class table"):
        load_checkpoint(tmp_path / "small.pt")
    save_checkpoint(tmp_path / "ok.pt", SegmentationNet(widths=(4, 4, 4, 4), head_width=4))
    data = torch.load(tmp_path / "ok.pt", weights_only=True)
    torch.save({k: v for k, v in data.items() if k != "classes"}, tmp_path / "no_classes.pt")
    with pytest.raises(CheckpointError, match=r"lacks \['classes'\]"):
        load_checkpoint(tmp_path / "no_classes.pt")
    torch.save({**data, "state_dict": {}}, tmp_path / "no_weights.pt")
    with pytest.raises(CheckpointError, match="weights do not fit"):
        load_checkpoint(tmp_path / "no_weights.pt")


def test_confusion_matrix_and_sweep_by_hand():
    cm = ConfusionMatrix(num_classes=3)
    cm.add(torch.tensor([0, 0, 1, 2]), torch.tensor([0, 1, 1, 1]))
    iou = cm.iou()
    assert iou[0].item() == pytest.approx(0.5) and iou[1].item() == pytest.approx(1 / 3)
    assert iou[2].item() == 0.0 and cm.summary()["pixel_accuracy"] == 0.5
    sweep = ThresholdSweep()
    sweep.add(torch.tensor([0, 1]), torch.tensor([0, 1]), torch.tensor([0.95, 0.6]))
    sweep.add(torch.tensor([1, 2]), torch.tensor([2, 2]), torch.tensor([0.9, 0.4]))
    at_09 = next(s for s in sweep.result() if s["threshold"] == 0.9)
    assert at_09["kept"] == 0.5 and at_09["precision"] == 0.5 and at_09["recall"] == 0.25


def test_tiny_training_run_writes_everything_and_resumes(tmp_path):
    budget = SimStepBudget(100)
    metrics = train_segmentation(TINY, tmp_path, budget=budget, progress=False)
    assert budget.used == 14 and metrics["sim_steps"] == 14
    for name in ("segmenter.pt", "last.pt", "metrics.json", "MODEL_CARD.md"):
        assert (tmp_path / name).is_file()
    assert 0 <= metrics["miou_all"] <= 1 and len(metrics["threshold_sweep"]) == 6
    assert json.loads((tmp_path / "metrics.json").read_text())["steps"] == 6
    assert "train.py algo=segmentation" in (tmp_path / "MODEL_CARD.md").read_text()
    again = train_segmentation(TINY, tmp_path, budget=SimStepBudget(100), progress=False)
    assert again["miou_all"] == metrics["miou_all"], "a finished run resumes to the same model"


@pytest.mark.parametrize("precision", ["float32", "bfloat16"])
def test_a_crash_mid_training_resumes_to_the_uninterrupted_model(tmp_path, monkeypatch, precision):
    config = {**TINY, "precision": precision}
    full = train_segmentation(config, tmp_path / "full", budget=SimStepBudget(100), progress=False)
    real_batch = training.CropSampler.batch

    def crash_at_step_3(self, *, step, size):
        if step == 3:  # after the checkpoint of step 2, before the one of step 4
            raise KeyboardInterrupt
        return real_batch(self, step=step, size=size)

    monkeypatch.setattr(training.CropSampler, "batch", crash_at_step_3)
    with pytest.raises(KeyboardInterrupt):
        train_segmentation(config, tmp_path / "cut", budget=SimStepBudget(100), progress=False)
    monkeypatch.setattr(training.CropSampler, "batch", real_batch)
    resumed = train_segmentation(
        config, tmp_path / "cut", budget=SimStepBudget(100), progress=False
    )
    a, _ = load_checkpoint(tmp_path / "full" / "segmenter.pt")
    b, _ = load_checkpoint(tmp_path / "cut" / "segmenter.pt")
    for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True):
        torch.testing.assert_close(x, y)
    assert resumed["miou_all"] == pytest.approx(full["miou_all"])
    assert all(p.dtype == torch.float32 for p in a.parameters()), "mixed precision: float32 weights"


def test_crops_are_even_aligned_deterministic_and_centred_on_objects_of_every_class(tmp_path):
    config = ImageSetConfig(**{**TINY["train_images"], "width": 40, "height": 30})
    collect_ground_truth_images(tmp_path, config, progress=False)
    data = GroundTruthImages(tmp_path)
    sampler = training.CropSampler(data, crop=13, object_share=1.0, seed=0)
    assert sampler.crop == 12, "odd crops are cut to even, keeping output pixels aligned"
    inputs, label = sampler.batch(step=5, size=20)
    assert inputs.shape == (20, 5, 12, 12) and label.shape == (20, 12, 12)
    again = sampler.batch(step=5, size=20)
    assert torch.equal(again[1], label) and not torch.equal(
        sampler.batch(step=6, size=20)[1], label
    )
    assert (label != CLASS_INDEX["structure"]).flatten(1).any(1).all(), "each on an object"
    # Drawn by class, the class of the fewest pixels is in about 1/K of the crops (K
    # classes shown); drawn by pixel it would be in hardly any.
    labels = torch.cat([sampler.batch(step=s, size=50)[1] for s in range(20)]).flatten(1)
    shown = torch.from_numpy(sampler.arrays["label"]).flatten().bincount()
    shown[CLASS_INDEX["structure"]] = 0
    rarest = int(torch.where(shown > 0, shown, shown.max() + 1).argmin())
    assert shown[rarest] / shown.sum() < 0.01
    assert (labels == rarest).any(1).float().mean() >= 0.5 / len(sampler.anchors)
    with pytest.raises(ValueError, match="object_crop_share"):
        training.CropSampler(data, crop=12, object_share=1.5, seed=0)


def test_class_anchors_are_pixels_of_their_class_in_each_image_showing_it():
    labels = np.zeros((3, 4, 5), np.uint8)  # structure everywhere, then two objects
    labels[0, 1, 2] = labels[2, 3, 4] = 7
    labels[1, :2, :] = 9
    anchors = training._class_anchors(labels, 4, np.random.default_rng(0))
    assert [images.tolist() for images, _ in anchors] == [[0, 2], [1]]
    for cls, (images, pixels) in zip((7, 9), anchors, strict=True):
        assert pixels.shape == (len(images), 4)
        assert (labels.reshape(3, -1)[images[:, None], pixels] == cls).all()


def test_flipped_crops_mirror_inputs_and_labels_together(tmp_path):
    config = ImageSetConfig(**{**TINY["train_images"], "width": 40, "height": 30})
    collect_ground_truth_images(tmp_path, config, progress=False)
    data = GroundTruthImages(tmp_path)
    kept, flipped = (
        training.CropSampler(data, crop=12, object_share=0.5, seed=0, flip=flip)
        for flip in (False, True)
    )
    (inputs, label), (f_inputs, f_label) = (
        kept.batch(step=2, size=16),
        flipped.batch(step=2, size=16),
    )
    mirrored = [bool(torch.equal(f_inputs[i], inputs[i].flip(-1))) for i in range(16)]
    same = [bool(torch.equal(f_inputs[i], inputs[i])) for i in range(16)]
    assert all(m or s for m, s in zip(mirrored, same, strict=True))
    assert 3 <= sum(m and not s for m, s in zip(mirrored, same, strict=True)) <= 13
    for i in range(16):  # the labels follow their inputs (a blank crop is its own mirror)
        assert torch.equal(f_label[i], label[i].flip(-1) if mirrored[i] else label[i])


def test_class_weights_favour_rare_classes(tmp_path):

    config = ImageSetConfig(**TINY["train_images"])
    collect_ground_truth_images(tmp_path, config, progress=False)
    data = GroundTruthImages(tmp_path)
    assert training._class_weights(data, "none", len(CLASSES)) is None
    weights = training._class_weights(data, "inverse_sqrt_frequency", len(CLASSES))
    labels = torch.cat(
        [torch.from_numpy(data.shard(k)["label"]).flatten().long() for k in range(3)]
    )
    counts = torch.bincount(labels, minlength=len(CLASSES))
    common, rare = int(counts.argmax()), int(torch.where(counts > 0, counts, 10**9).argmin())
    assert weights[rare] > weights[common]
    with pytest.raises(ValueError, match="class_weighting"):
        training._class_weights(data, "focal", len(CLASSES))


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [("dice_weight", -1.0, "dice_weight must be >= 0"), ("precision", "half", "valid: float32")],
)
def test_bad_training_options_are_refused_before_rendering(tmp_path, option, value, message):
    with pytest.raises(ValueError, match=message):
        train_segmentation({**TINY, option: value}, tmp_path, budget=SimStepBudget(100))
    assert not any(tmp_path.iterdir()), "nothing was written"


def test_soft_dice_loss_weighs_each_present_class_alike():
    target = torch.zeros(1, 10, 10, dtype=torch.int64)
    target[0, 0, 0] = 1  # one pixel of class 1 among 99 of class 0
    right = torch.full((1, 3, 10, 10), -20.0)
    right[:, 0] = 20.0
    right[0, :, 0, 0] = torch.tensor([-20.0, 20.0, -20.0])
    all_zero = right.clone()
    all_zero[0, :, 0, 0] = torch.tensor([20.0, -20.0, -20.0])  # the small object missed
    assert float(training.soft_dice_loss(right.log_softmax(1), target)) < 1e-6
    # One wrong pixel in 100: the class it belonged to is lost, half of the mean Dice.
    missed = training.soft_dice_loss(all_zero.log_softmax(1), target)
    assert float(missed) == pytest.approx(0.5, abs=0.01)
    uniform = torch.zeros(1, 3, 10, 10, requires_grad=True)
    training.soft_dice_loss(uniform.log_softmax(1), target).backward()
    assert uniform.grad[0, 1, 0, 0] < 0, "raising the missed class's logit lowers the loss"


@pytest.mark.parametrize(("context_blocks", "image_pooling"), [(0, False), (2, True)])
def test_the_segmenter_runs_a_folded_network_that_predicts_what_the_checkpoint_does(
    tmp_path, context_blocks, image_pooling
):
    torch.manual_seed(0)
    net = SegmentationNet(
        widths=(8, 8, 8, 8),
        head_width=8,
        context_blocks=context_blocks,
        image_pooling=image_pooling,
    )
    net.train()
    x = torch.rand(2, 5, 16, 16)
    for _ in range(3):  # move the BatchNorm statistics away from their defaults
        net(x)
    save_checkpoint(tmp_path / "s.pt", net)
    segmenter = LearnedSegmenter(checkpoint=tmp_path / "s.pt")
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in segmenter.net.modules())
    rgb = torch.randint(0, 256, (2, 16, 16, 3), dtype=torch.uint8)
    depth = torch.rand(2, 16, 16) * 3
    k = torch.tensor([[8.0, 0, 8], [0, 8, 8], [0, 0, 1]]).expand(2, 3, 3)
    pose = torch.tensor([0.0, 0, 1.5, 0, 0.5]).expand(2, 5)
    out = segmenter(rgb, depth, k, pose)
    reference, _ = load_checkpoint(tmp_path / "s.pt")
    assert reference.architecture == net.architecture
    with torch.inference_mode():
        inputs = reference.prepare(rgb, depth, pixel_heights(depth, k, pose))
        confidence, index = reference.predict(inputs)
    assert torch.equal(out.class_index, index)
    torch.testing.assert_close(out.confidence, confidence, atol=1e-4, rtol=1e-4)
