"""SemanticMapTransform on our env (alone, batched, in and around ParallelEnv) and a foreign env."""

from __future__ import annotations

import functools
import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase, ParallelEnv, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from envs import ACTIONS, CLASS_INDEX, RearrangeEnv, TaskKey
from mass_rl.mapping import VoxelGrid
from mass_rl.transforms import (
    COMPACT_TOP_DOWN_CLASSES,
    PHASE_NAMES,
    SemanticMapTransform,
    ground_truth_map_transform,
)

RES = 24
KEYS = [TaskKey("val", "kitchen", 0, 20, e) for e in range(3)]
ROTATE_LEFT, DONE = ACTIONS.index("rotate_left"), ACTIONS.index("done")


def make_env() -> RearrangeEnv:
    return RearrangeEnv(tasks=KEYS, width=RES, height=RES, privileged=True)


def make_mapped_env(**options) -> TransformedEnv:
    return TransformedEnv(make_env(), ground_truth_map_transform(**options))


def act(env, td, action: int):
    td = td.set("action", torch.full(env.batch_size, action, dtype=torch.int64))
    return env.step_mdp(env.step(td))


@pytest.fixture(scope="module")
def mapped():
    env = make_mapped_env(both_phases=True)
    yield env
    env.close()


class TestOnOurEnv:
    def test_check_env_specs(self, mapped):
        check_env_specs(mapped, seed=0)

    def test_outputs(self, mapped):
        td = mapped.reset()
        top = td["map", "top_down"]
        assert top.shape == (len(CLASS_INDEX), 64, 64) and top.dtype == torch.float32
        assert 0 < top.max() <= 1
        torch.testing.assert_close(td["map", "walkthrough"], top)
        assert td["map", "unshuffle"].max() == 0

    def test_walkthrough_map_survives_the_unshuffle_and_reset_clears_both(self, mapped):
        td = mapped.reset()
        for _ in range(3):
            td = act(mapped, td, ROTATE_LEFT)
        walkthrough = mapped.transform.voxel_map(0, 0)
        seen = walkthrough.num_voxels
        assert seen > 0 and mapped.transform.voxel_map(0, 1).num_voxels == 0
        td = act(mapped, td, DONE)  # ends the walkthrough: this frame is the unshuffle's first
        assert td["phase"].item() == 1
        td = act(mapped, td, ROTATE_LEFT)
        assert walkthrough.num_voxels == seen, "the walkthrough map no longer changes"
        assert mapped.transform.voxel_map(0, 1).num_voxels > 0
        torch.testing.assert_close(td["map", "top_down"], td["map", "unshuffle"])
        assert not torch.equal(td["map", "walkthrough"], td["map", "unshuffle"])
        mapped.reset()
        assert mapped.transform.voxel_map(0, 1).num_voxels == 0
        assert walkthrough.counts.max() == 1, "one frame since the reset"

    def test_the_map_sees_what_the_segmentation_sees(self, mapped):
        td = mapped.reset()
        classes = set(td["privileged", "semantic"].unique().tolist()) - {0}
        in_map = set((td["map", "top_down"].amax((1, 2)) > 0).nonzero().flatten().tolist())
        assert classes and in_map <= classes | {0}
        assert len(in_map & classes) >= len(classes) // 2  # some classes lie only in the floor band

    def test_map_options_reach_the_maps(self):
        env = make_mapped_env(map_options={"carve_free_space": True, "detection_threshold": 0.5})
        try:
            env.reset()
            vmap = env.transform.voxel_map(0, 0)
            assert vmap.carve_free_space and vmap.detection_threshold == 0.5
        finally:
            env.close()


class TestBatched:
    @pytest.mark.parametrize("batched_cls", [SerialEnv, ParallelEnv])
    def test_outside_the_batched_env(self, batched_cls):
        env = TransformedEnv(batched_cls(2, make_env), ground_truth_map_transform())
        try:
            check_env_specs(env, seed=0)
            assert env.transform.num_envs == 2
        finally:
            env.close()

    def test_inside_parallel_env(self):
        env = ParallelEnv(2, functools.partial(make_mapped_env))
        try:
            check_env_specs(env, seed=0)
            assert env.rollout(3)["next", "map", "top_down"].shape == (2, 3, 66, 64, 64)
        finally:
            env.close()

    def test_partial_reset_clears_only_its_env(self):
        env = TransformedEnv(SerialEnv(2, make_env), ground_truth_map_transform())
        try:
            td = env.reset()
            for _ in range(3):
                td = act(env, td, ROTATE_LEFT)
            maps = [env.transform.voxel_map(i, 0) for i in range(2)]
            before = [m.num_voxels for m in maps]
            kept = td["map", "top_down"][1].clone()
            td["_reset"] = torch.tensor([[True], [False]])
            td = env.reset(td)
            assert maps[0].counts.max() == 1 and maps[0].num_voxels < before[0]
            assert maps[1].num_voxels == before[1]
            torch.testing.assert_close(td["map", "top_down"][1], kept)
        finally:
            env.close()


class FloorAndBoxEnv(EnvBase):
    """A foreign env: a camera 1.2 m above a floor, looking straight down at a box.

    Its own key names and a 24x32 image with focal length 20 px. The box's
    top, 0.4 m high, covers x in [0.2, 0.6] and y in [-0.2, 0.2]; its pixels
    are labelled ``BOX``, the floor's 0. Each step moves the camera 5 cm along +x.
    """

    H, W, F, HEIGHT, TOP = 24, 32, 20.0, 1.2, 0.4
    BOX = CLASS_INDEX["mug"]

    def __init__(self):
        super().__init__(batch_size=())
        self.observation_spec = Composite(
            z=Unbounded((self.H, self.W)),
            K=Unbounded((3, 3)),
            cam=Unbounded((5,)),
            labels=Bounded(0, len(CLASS_INDEX) - 1, (self.H, self.W), dtype=torch.int64),
            shape=(),
        )
        self.action_spec = Categorical(2, shape=())
        self.reward_spec = Unbounded((1,))
        self.x = 0.0

    # Where K puts the principal point beyond the project's convention (0: cx = (W - 1) / 2).
    K_SHIFT = 0.0

    def _frame(self) -> TensorDict:
        cx, cy = (self.W - 1) / 2, (self.H - 1) / 2
        v, u = torch.meshgrid(torch.arange(self.H), torch.arange(self.W), indexing="ij")
        depth_top = self.HEIGHT - self.TOP
        # Looking down with yaw 0, camera right = -y and camera down = -x (world).
        x = self.x - (v - cy) / self.F * depth_top
        y = -(u - cx) / self.F * depth_top
        on_box = (x >= 0.2) & (x <= 0.6) & (y.abs() <= 0.2)
        depth = torch.where(on_box, depth_top, self.HEIGHT).float()
        shift = self.K_SHIFT
        k = torch.tensor([[self.F, 0, cx + shift], [0, self.F, cy + shift], [0, 0, 1]])
        cam = torch.tensor([self.x, 0.0, self.HEIGHT, 0.0, math.pi / 2])
        labels = torch.where(on_box, self.BOX, 0)
        return TensorDict(z=depth, K=k, cam=cam, labels=labels)

    def _reset(self, tensordict, **kwargs):
        self.x = 0.0
        return self._frame().update(self.full_done_spec.zero())

    def _step(self, tensordict):
        self.x += 0.05
        out = self._frame()
        out.set("reward", torch.zeros(1))
        return out.update(self.full_done_spec.zero())

    def _set_seed(self, seed):
        pass


def foreign_transform(**options) -> SemanticMapTransform:
    return SemanticMapTransform(
        depth_key="z",
        intrinsics_key="K",
        pose_key="cam",
        phase_key=None,
        rgb_key=None,
        class_index_key="labels",
        out_key="semantic_map",
        **options,
    )


class TestForeignEnv:
    def test_check_env_specs(self):
        check_env_specs(TransformedEnv(FloorAndBoxEnv(), foreign_transform()), seed=0)

    def test_box_voxels_lie_on_the_box_top(self):
        grid = VoxelGrid()
        env = TransformedEnv(FloorAndBoxEnv(), foreign_transform(map_options={"grid": grid}))
        td = env.rollout(3)
        box = env.transform.voxel_map(0, 0).class_voxels(FloorAndBoxEnv.BOX, world=True)
        assert len(box) > 0
        tol = grid.voxel_size
        assert box[:, 2].sub(FloorAndBoxEnv.TOP).abs().max() <= tol
        assert box[:, 0].min() >= 0.2 - tol and box[:, 0].max() <= 0.6 + tol
        assert box[:, 1].abs().max() <= 0.2 + tol
        top = td["next", "semantic_map", "top_down"][-1, FloorAndBoxEnv.BOX]
        cells = (top > 0).nonzero() * 0.25 + torch.tensor(grid.lower[:2])  # cell corners
        assert cells[:, 0].min() >= 0.0 and cells[:, 0].max() <= 0.6
        assert cells[:, 1].min() >= -0.25 and cells[:, 1].max() <= 0.2


class HalfIntegerFloorAndBoxEnv(FloorAndBoxEnv):
    """The same camera, its ``K`` written with pixel centres at ``u + 0.5`` (cx = W / 2)."""

    K_SHIFT = 0.5


def box_voxels(env_cls, **options) -> torch.Tensor:
    env = TransformedEnv(env_cls(), foreign_transform(**options))
    env.rollout(3)
    return env.transform.voxel_map(0, 0).class_voxels(FloorAndBoxEnv.BOX)


class TestForeignConventions:
    def test_half_integer_pixel_centres_map_like_integer_ones(self):
        reference = box_voxels(FloorAndBoxEnv)
        assert torch.equal(box_voxels(HalfIntegerFloorAndBoxEnv, pixel_centers="half_integer"),
                           reference)  # fmt: skip
        # Read with the wrong convention, the same frames give other voxels.
        assert not torch.equal(box_voxels(HalfIntegerFloorAndBoxEnv), reference)

    def test_frames_outside_the_grid_warn_once(self):
        far = VoxelGrid(lower=(100.0, 100.0, 0.0), shape=(20, 20, 20))
        env = TransformedEnv(FloorAndBoxEnv(), foreign_transform(map_options={"grid": far}))
        with pytest.warns(RuntimeWarning, match="outside the map's grid") as caught:
            env.rollout(3)
        assert len([w for w in caught if "outside the map's grid" in str(w.message)]) == 1

    def test_per_step_work_runs_at_one_thread_and_restores_the_callers(self, monkeypatch):
        from mass_rl.mapping import SemanticVoxelMap

        seen, update = [], SemanticVoxelMap.update

        def recording_update(self, *args, **kwargs):
            seen.append(torch.get_num_threads())
            return update(self, *args, **kwargs)

        monkeypatch.setattr(SemanticVoxelMap, "update", recording_update)
        before = torch.get_num_threads()
        torch.set_num_threads(2)
        try:
            TransformedEnv(FloorAndBoxEnv(), foreign_transform()).rollout(3)
            assert torch.get_num_threads() == 2
        finally:
            torch.set_num_threads(before)
        assert seen == [1] * 4  # the reset's frame and three steps'


class TestBadInput:
    @pytest.mark.parametrize(
        ("options", "match"),
        [
            ({"class_index_key": None}, "exactly one"),
            ({"class_probs_key": "probs"}, "exactly one"),
            ({"class_index_key": None, "class_probs_key": "p", "confidence_key": "c"}, "goes with"),
        ],
    )
    def test_class_inputs(self, options, match):
        with pytest.raises(ValueError, match=match):
            SemanticMapTransform(**options)

    @pytest.mark.parametrize(
        ("options", "match"),
        [
            ({"pixel_centers": "opencv"}, "'integer', 'half_integer'"),
            ({"threads": 0}, "at least 1"),
        ],
    )
    def test_bad_pixel_centers_and_threads(self, options, match):
        with pytest.raises(ValueError, match=match):
            SemanticMapTransform(**options)

    def test_bad_map_option(self):
        with pytest.raises(ValueError, match="epsilon"):
            SemanticMapTransform(map_options={"epsilon": 2.0})

    def test_voxel_map_out_of_range(self, mapped):
        mapped.reset()
        with pytest.raises(IndexError, match="env_index"):
            mapped.transform.voxel_map(1)
        with pytest.raises(IndexError, match="phase"):
            mapped.transform.voxel_map(0, 2)

    def test_other_batch_size(self, mapped):
        mapped.reset()
        batch = TensorDict({"depth": torch.zeros(3, RES, RES)}, batch_size=(3,))
        with pytest.raises(ValueError, match="holds maps for 1 envs"):
            mapped.transform._call(batch)


# -- the kept top-down maps: only touched cells are recomputed, the result is the full map ------
WALK = ["rotate_left", "move_ahead", "look_down", "move_ahead", "rotate_right", "done"]
UNSHUFFLE = ["rotate_right", "move_ahead", "look_up", "move_left"]


def assert_full_top_downs(env, td, index: int = 0):
    """Each phase's output of env ``index`` equals a full ``top_down`` of its map, bit for bit."""
    transform = env.transform
    out = td["map"] if td.batch_dims == 0 else td["map"][index]
    for phase, name in enumerate(PHASE_NAMES):
        vmap = transform.voxel_map(index, phase)
        full = vmap.top_down(cell_size=transform.cell_size, z_range=transform.z_range)
        assert torch.equal(out[name], full), name
    phase = int(td["phase"].reshape(-1)[index])
    assert torch.equal(out["top_down"], out[PHASE_NAMES[phase]])


@pytest.mark.parametrize("carve", [False, True])
def test_kept_top_down_equals_the_full_one_every_step(carve):
    env = TransformedEnv(
        RearrangeEnv(split="val", width=48, height=48, privileged=True),
        ground_truth_map_transform(both_phases=True, map_options={"carve_free_space": carve}),
    )
    deleted = 0
    try:
        for _ in range(2):  # the second reset clears maps that hold voxels
            td = env.reset()
            assert_full_top_downs(env, td)
            assert td["map", "unshuffle"].max() == 0
            for action in WALK + UNSHUFFLE:
                before = {m: m.keys for m in (env.transform.voxel_map(0, p) for p in (0, 1))}
                td = act(env, td, ACTIONS.index(action))
                assert_full_top_downs(env, td)
                deleted += sum(int((~torch.isin(k, m.keys)).sum()) for m, k in before.items())
            assert td["phase"].item() == 1
            assert td["map", "walkthrough"].max() > 0 and td["map", "unshuffle"].max() > 0
    finally:
        env.close()
    assert (deleted > 0) == carve, "carving deleted voxels, and their cells were recomputed"


def test_kept_top_down_after_a_partial_reset():
    env = TransformedEnv(SerialEnv(2, make_env), ground_truth_map_transform(both_phases=True))
    try:
        td = env.reset()
        for action in ["rotate_left", "move_ahead", "done", "rotate_left"]:
            td = act(env, td, ACTIONS.index(action))
        td["_reset"] = torch.tensor([[True], [False]])
        td = env.reset(td)
        for action in ["rotate_left", "move_ahead"]:
            for index in range(2):
                assert_full_top_downs(env, td, index)
            td = act(env, td, ACTIONS.index(action))
        assert td["phase"].flatten().tolist() == [0, 1]
        for index in range(2):
            assert_full_top_downs(env, td, index)
    finally:
        env.close()


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({}, r"'class_index' \(class_index_key\).*SegmentationTransform"),
        ({"class_index_key": ("privileged", "class_index"), "phase_key": "stage"},
         r"'stage' \(phase_key\).*set phase_key= to the key that holds it or None"),
    ],
)  # fmt: skip
def test_a_missing_input_key_is_named_when_the_env_is_built(options, match):
    from torchrl.envs import TransformedEnv

    from envs import RearrangeEnv
    from mass_rl.transforms import SemanticMapTransform

    env = TransformedEnv(RearrangeEnv(split="val", width=32, height=32, privileged=True),
                         SemanticMapTransform(**options))  # fmt: skip
    try:
        with pytest.raises(KeyError, match=match):
            _ = env.observation_spec  # built on first read
    finally:
        env.close()


# -- outside a TransformedEnv: clear / fuse, how MassAgent keeps its maps ------------------------
def test_fusing_frames_by_hand_gives_the_env_transforms_maps():
    env = make_mapped_env()
    by_hand = ground_truth_map_transform()
    try:
        td = env.reset()
        by_hand.clear()
        for action in ["rotate_left", "move_ahead", "done", "rotate_left"]:
            by_hand.fuse(td)
            td = act(env, td, ACTIONS.index(action))
        by_hand.fuse(td)
        for phase in (0, 1):
            ours, theirs = by_hand.voxel_map(0, phase), env.transform.voxel_map(0, phase)
            assert ours.num_voxels > 0
            assert torch.equal(ours.keys, theirs.keys)
            assert torch.equal(ours.top_down(), theirs.top_down())
        by_hand.clear()
        assert by_hand.voxel_map(0, 0).num_voxels == by_hand.voxel_map(0, 1).num_voxels == 0
    finally:
        env.close()


def test_fuse_before_clear_or_for_an_unknown_env_is_an_index_error():
    transform = ground_truth_map_transform()
    with pytest.raises(IndexError, match="outside the 0 maps held"):
        transform.fuse(TensorDict({}, batch_size=()))
    transform.clear()
    with pytest.raises(IndexError, match="outside the 1 maps held"):
        transform.clear(1)


# -- write_observations=False: maps kept, read on demand (the high-level search env) ------------
@pytest.mark.parametrize("compact", [False, True])
def test_maps_read_on_demand_equal_the_written_observations(compact):
    options = {"top_down_dtype": "uint8", "top_down_classes": COMPACT_TOP_DOWN_CLASSES}
    options = options if compact else {}
    written = make_mapped_env(both_phases=True, **options)
    kept = make_mapped_env(write_observations=False, **options)
    try:
        for env in (written, kept):  # both: the same episodes follow
            check_env_specs(env, seed=0)
        assert ("map", "top_down") not in kept.observation_spec.keys(True)
        td, td_kept = written.reset(), kept.reset()
        assert "map" not in td_kept.keys()
        # Read after several steps, so the cells of many frames are brought up to date at once.
        for checkpoint in (["rotate_left"] * 3, ["move_ahead", "done", "rotate_left"]):
            for action in checkpoint:
                td = act(written, td, ACTIONS.index(action))
                td_kept = act(kept, td_kept, ACTIONS.index(action))
            assert td["map", "top_down"].max() > 0
            assert torch.equal(kept.transform.top_down(), td["map", "top_down"])
        assert torch.equal(kept.transform.top_down(phase=0), td["map", "walkthrough"])
        assert kept.transform.top_down().dtype == td["map", "top_down"].dtype
    finally:
        written.close()
        kept.close()


def test_reading_a_map_before_any_frame_is_an_index_error():
    with pytest.raises(IndexError, match="outside the 0 maps held"):
        ground_truth_map_transform(write_observations=False).top_down()
