"""GroundTruthSegmenter and SegmentationTransform, alone and feeding the map transform."""

from __future__ import annotations

import functools

import pytest
import torch
from torchrl.envs import Compose, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from envs import CLASSES, RearrangeEnv, TaskKey
from mass_rl.perception import (
    GroundTruthSegmenter,
    LearnedSegmenter,
    SegmentationTransform,
    Segmenter,
)
from mass_rl.perception.learned import save_checkpoint
from mass_rl.perception.model import SegmentationNet
from mass_rl.transforms import SemanticMapTransform

RES = 24
KEYS = [TaskKey("val", "living_room", 0, 20, e) for e in range(2)]


def make_env() -> RearrangeEnv:
    return RearrangeEnv(tasks=KEYS, width=RES, height=RES, privileged=True)


def test_ground_truth_segmenter_is_one_hot():
    semantic = torch.tensor([[[0, 3], [9, 9]]], dtype=torch.int64)
    seg = GroundTruthSegmenter()(semantic)
    assert torch.equal(seg.class_index, semantic) and seg.class_index.dtype == torch.int64
    assert torch.equal(seg.confidence, torch.ones(1, 2, 2))
    with pytest.raises(ValueError, match="integer classes"):
        GroundTruthSegmenter()(semantic.float())


def test_transform_writes_what_the_simulator_segmented():
    env = TransformedEnv(make_env(), SegmentationTransform(GroundTruthSegmenter()))
    try:
        check_env_specs(env, seed=0)
        rollout = env.rollout(3)
        for td in (rollout, rollout["next"]):
            assert torch.equal(td["class_index"], td["privileged", "semantic"])
            assert torch.all(td["class_confidence"] == 1)
        assert env.observation_spec["class_index"].shape == (RES, RES)
    finally:
        env.close()


def test_feeds_the_map_transform_in_a_batched_env():
    transforms = Compose(
        SegmentationTransform(GroundTruthSegmenter()),
        SemanticMapTransform(confidence_key="class_confidence"),
    )
    env = TransformedEnv(SerialEnv(2, functools.partial(make_env)), transforms)
    try:
        check_env_specs(env, seed=0)
        top = env.rollout(2)["next", "map", "top_down"]
        assert top.shape == (2, 2, len(CLASSES), 64, 64) and top.max() > 0
    finally:
        env.close()


def test_only_segmenters_are_accepted():
    with pytest.raises(TypeError, match="Segmenter"):
        SegmentationTransform(lambda rgb: rgb)
    assert issubclass(GroundTruthSegmenter, Segmenter)


def test_a_learned_segmenter_runs_in_the_transform_batched(tmp_path):
    save_checkpoint(tmp_path / "s.pt", SegmentationNet(widths=(4, 4, 4, 4), head_width=4))
    segmenter = LearnedSegmenter(checkpoint=tmp_path / "s.pt")
    assert segmenter.in_keys == ("rgb", "depth", "intrinsics", "pose")
    env = TransformedEnv(
        SerialEnv(2, make_env), SegmentationTransform(segmenter, class_index_key="seg")
    )
    try:
        check_env_specs(env, seed=0)
        td = env.rollout(2)
        assert td["seg"].shape == (2, 2, RES, RES)
        assert 0 <= int(td["seg"].min()) and int(td["seg"].max()) < len(CLASSES)
        assert torch.all((td["class_confidence"] > 0) & (td["class_confidence"] <= 1))
    finally:
        env.close()
