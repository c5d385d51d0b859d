"""SemanticMapTransform's compact outputs: dtype, channel selection, specs and bad options."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import check_env_specs

from envs import (
    ACTIONS,
    CLASS_INDEX,
    CLASSES,
    OPENABLE_TYPES,
    PICKUPABLE_TYPES,
    RearrangeEnv,
    TaskKey,
)
from mass_rl.transforms import PHASE_NAMES, SemanticMapTransform, ground_truth_map_transform
from mass_rl.transforms.semantic_map import COMPACT_TOP_DOWN_CLASSES

RES = 32
KEYS = [TaskKey("val", "kitchen", 0, 20, e) for e in range(2)]
# A walkthrough that sees several classes, then the unshuffle's first frames.
ACTS = ["rotate_left", "move_ahead", "look_down", "rotate_right", "done", "rotate_right"]
OUTPUTS = ("top_down", *PHASE_NAMES)
PICKED = ("pot", "structure", "fridge", "mug")  # out of CLASSES order; no mug in view


def make_env(*transforms) -> TransformedEnv:
    env = RearrangeEnv(tasks=KEYS, width=RES, height=RES, privileged=True)
    return TransformedEnv(env, Compose(*transforms))


def frames(env):
    """The tensordicts of a reset and the steps of ACTS."""
    td = env.reset()
    yield td
    for action in ACTS:
        td = td.set("action", torch.tensor(ACTIONS.index(action)))
        td = env.step_mdp(env.step(td))
        yield td


def reference():
    return ground_truth_map_transform(both_phases=True)


def compact(**options):
    return ground_truth_map_transform(out_key="compact", both_phases=True, **options)


@pytest.mark.parametrize(
    "options",
    [
        {"top_down_dtype": "uint8", "top_down_classes": COMPACT_TOP_DOWN_CLASSES},
        {"top_down_dtype": "float16"},
        {"top_down_dtype": torch.uint8, "top_down_classes": PICKED},
    ],
    ids=["uint8-preset", "float16-all", "uint8-picked"],
)
def test_check_env_specs(options):
    env = make_env(ground_truth_map_transform(both_phases=True, **options))
    try:
        check_env_specs(env, seed=0)
        transform = env.transform[0]
        for name in OUTPUTS:
            spec = env.observation_spec["map", name]
            assert spec.dtype == transform.top_down_dtype
            assert spec.shape == transform.top_down_shape
            high = 255 if spec.dtype == torch.uint8 else 1
            assert spec.space.low.min() == 0 and spec.space.high.max() == high
    finally:
        env.close()


def test_uint8_is_the_rounded_float32_output_on_the_same_frames():
    env = make_env(reference(), compact(top_down_dtype="uint8"))
    try:
        halves = 0
        for td in frames(env):
            for name in OUTPUTS:
                full, small = td["map", name], td["compact", name]
                assert small.dtype == torch.uint8 and small.shape == full.shape
                assert torch.equal(small, torch.round(full * 255).to(torch.uint8)), name
                halves += int((full == 0.5).sum())
        assert td["map", "walkthrough"].max() > 0 and td["map", "unshuffle"].max() > 0
        assert halves > 0, "p = 0.5 (127.5, rounded half to even: 128) was exercised"
    finally:
        env.close()


def test_channel_selection_picks_the_named_channels_in_order():
    env = make_env(
        reference(),
        compact(top_down_classes=PICKED),
        ground_truth_map_transform(
            out_key="preset", top_down_dtype="uint8", top_down_classes=COMPACT_TOP_DOWN_CLASSES
        ),
    )
    picked = [CLASS_INDEX[name] for name in PICKED]
    preset = [CLASS_INDEX[name] for name in COMPACT_TOP_DOWN_CLASSES]
    try:
        for td in frames(env):
            for name in OUTPUTS:
                full = td["map", name]
                assert torch.equal(td["compact", name], full[picked]), name
            expected = torch.round(td["map", "top_down"][preset] * 255).to(torch.uint8)
            assert torch.equal(td["preset", "top_down"], expected)
        seen = td["map", "walkthrough"][picked].amax((1, 2))
        assert (seen > 0).tolist() == [True, True, True, False], (
            "the test sees pot, structure, fridge"
        )
    finally:
        env.close()


def test_the_preset_fits_a_2048_frame_rollout_in_half_a_gigabyte():
    assert COMPACT_TOP_DOWN_CLASSES == ("structure", *OPENABLE_TYPES, *PICKUPABLE_TYPES)
    transform = ground_truth_map_transform(
        top_down_dtype="uint8", top_down_classes=COMPACT_TOP_DOWN_CLASSES
    )
    assert transform.top_down_shape == (48, 64, 64)
    assert transform.top_down_nbytes == 196_608
    assert 2048 * transform.top_down_nbytes < 0.5e9
    assert ground_truth_map_transform().top_down_nbytes == len(CLASSES) * 64 * 64 * 4


class TestBadOptions:
    @pytest.mark.parametrize("dtype", ["float64", "int8", "half", torch.float64, None])
    def test_dtype(self, dtype):
        with pytest.raises(ValueError, match="'float32', 'float16', 'uint8'"):
            SemanticMapTransform(top_down_dtype=dtype)

    def test_unknown_class_names_are_listed_with_the_valid_ones(self):
        with pytest.raises(ValueError, match=r"\['chiar', 'Mug'\].*structure, counter.*sponge"):
            SemanticMapTransform(top_down_classes=["mug", "chiar", "Mug"])

    @pytest.mark.parametrize(
        ("classes", "match"), [([], "at least one"), (["mug", "cup", "mug"], r"\['mug'\]")]
    )
    def test_empty_or_repeated_classes(self, classes, match):
        with pytest.raises(ValueError, match=match):
            SemanticMapTransform(top_down_classes=classes)

    def test_a_single_name_is_not_a_sequence_of_names(self):
        with pytest.raises(TypeError, match="sequence of class names"):
            SemanticMapTransform(top_down_classes="mug")

    def test_class_names_need_the_class_table(self):
        with pytest.raises(ValueError, match="num_classes=66; got num_classes=4"):
            SemanticMapTransform(top_down_classes=["mug"], map_options={"num_classes": 4})

    def test_defaults_are_unchanged(self):
        transform = SemanticMapTransform()
        assert transform.top_down_dtype == torch.float32 and transform.top_down_classes is None
        assert transform.top_down_shape == (len(CLASSES), 64, 64)
