"""Instances: per class, 3D connected components of the voxels above a threshold."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from envs import CLASS_INDEX
from mass_rl.mapping import SemanticVoxelMap
from mass_rl.rearrange import InstanceExtractor, MapInstances, instances_from_voxels

BOOK, SHELF, MUG = CLASS_INDEX["book"], CLASS_INDEX["shelf"], CLASS_INDEX["mug"]
K = torch.tensor([[20.0, 0, 3.5], [0, 20, 3.5], [0, 0, 1]])  # 8 x 8 px, 5 cm a pixel at 1 m
POSE = torch.tensor([0.0, 0.0, 1.0, 0.0, 0.0])  # 1 m high, looking along +x


def wall_map(classes: np.ndarray, **options) -> SemanticVoxelMap:
    """A map of one frame of a wall 1 m ahead, one voxel per pixel, labelled ``classes``."""
    vmap = SemanticVoxelMap(**options)
    rgb = torch.full((8, 8, 3), 200, dtype=torch.uint8)
    vmap.update(torch.ones(8, 8), K, POSE, class_index=torch.as_tensor(classes), rgb=rgb)
    return vmap


class TestComponents:
    def test_stacked_objects_of_one_class_are_two_instances(self, grid, box):
        lower, upper = box((100, 100, 10), (104, 104, 12)), box((100, 100, 13), (104, 104, 15))
        found = instances_from_voxels(np.vstack([upper, lower]), BOOK, grid=grid)
        assert [i.num_voxels for i in found] == [32, 32]
        assert found[1].centroid[2] - found[0].centroid[2] == pytest.approx(0.15)
        # Seen from above (the official code's 2D contours) the two are one footprint.
        footprints = [set(map(tuple, i.voxels[:, :2].tolist())) for i in found]
        assert footprints[0] == footprints[1]

    def test_a_shelf_board_between_two_books_keeps_them_apart(self, grid, box):
        books = np.vstack([box((0, 0, 3), (3, 3, 5)), box((0, 0, 6), (3, 3, 8))])
        board = box((0, 0, 5), (3, 3, 6))
        voxels = np.vstack([books, board])
        classes = np.r_[np.full(len(books), BOOK), np.full(len(board), SHELF)]
        found = instances_from_voxels(voxels, classes, grid=grid)
        assert [(i.class_name, i.num_voxels) for i in found] == [
            ("shelf", 9),
            ("book", 18),
            ("book", 18),
        ]

    def test_touching_objects_of_one_class_merge(self, grid, box):
        found = instances_from_voxels(box((0, 0, 0), (2, 2, 4)), BOOK, grid=grid)
        assert len(found) == 1

    @pytest.mark.parametrize(
        "step, counts",
        [((1, 1, 1), {26: 1, 18: 3, 6: 3}), ((1, 1, 0), {26: 1, 18: 1, 6: 3})],
        ids=["corners", "edges"],
    )
    def test_connectivity(self, grid, step, counts):
        chain = np.arange(3)[:, None] * np.array(step) + 10
        for connectivity, expected in counts.items():
            found = instances_from_voxels(
                chain, MUG, grid=grid, connectivity=connectivity, min_voxels=1
            )
            assert len(found) == expected, connectivity

    def test_classes_never_mix(self, grid, box):
        voxels = box((0, 0, 0), (2, 1, 1))
        found = instances_from_voxels(
            np.vstack([voxels, voxels]), [BOOK, BOOK, MUG, MUG], grid=grid
        )
        assert [i.class_name for i in found] == sorted(["mug", "book"], key=CLASS_INDEX.get)

    def test_min_voxels_drops_small_components(self, grid):
        voxels = np.array([[0, 0, 0], [0, 0, 1], [5, 5, 5]])
        assert [i.num_voxels for i in instances_from_voxels(voxels, MUG, grid=grid)] == [2]
        found = instances_from_voxels(voxels, MUG, grid=grid, min_voxels=1)
        assert [i.num_voxels for i in found] == [2, 1]

    def test_statistics(self, grid):
        voxels = np.array([[160, 160, 2], [161, 160, 2]])
        colors = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        (mug,) = instances_from_voxels(
            voxels, MUG, grid=grid, colors=colors, probs=np.array([0.5, 1.0])
        )
        np.testing.assert_allclose(mug.centroid, [0.05, 0.025, 0.0], atol=1e-6)
        np.testing.assert_allclose(mug.color, [0.5, 0.0, 0.5])
        np.testing.assert_allclose(mug.lower, [0.0, 0.0, -0.025])
        np.testing.assert_allclose(mug.upper, [0.1, 0.05, 0.025])
        assert mug.confidence == pytest.approx(0.75)
        assert mug.to_dict()["class"] == "mug" and mug.to_dict()["num_voxels"] == 2

    def test_no_voxels_no_instances(self, grid):
        assert instances_from_voxels(np.zeros((0, 3)), MUG, grid=grid) == []

    @pytest.mark.parametrize(
        "options, match",
        [
            ({"connectivity": 8}, "connectivity must be one of"),
            ({"min_voxels": 0}, "min_voxels must be an int >= 1"),
            ({"voxels": [[320, 0, 0]]}, "inside the grid"),
            ({"class_index": 66}, "class indices must be in"),
            ({"voxels": [[0, 0, 0], [0, 0, 0]]}, "only once"),
            ({"colors": np.zeros((1, 3))}, "colors must be"),
        ],
    )
    def test_validation(self, grid, options, match):
        kwargs = {"voxels": [[0, 0, 0], [0, 0, 1]], "class_index": MUG, "grid": grid, **options}
        with pytest.raises(ValueError, match=match):
            instances_from_voxels(**kwargs)


class TestExtractor:
    def test_finds_the_classes_of_a_map(self):
        classes = np.zeros((8, 8), dtype=np.int64)
        classes[:, :4] = MUG  # the left half of the image
        found = InstanceExtractor()(wall_map(classes))
        assert [(i.class_name, i.num_voxels) for i in found.instances] == [("mug", 32)]
        np.testing.assert_allclose(found.instances[0].color, [200 / 255] * 3, rtol=1e-6)

    def test_stacked_books_in_a_map(self):
        classes = np.full((8, 8), BOOK)
        classes[3:5] = SHELF  # image rows 3-4: a board between two books
        found = InstanceExtractor()(wall_map(classes))
        books = [i for i in found.instances if i.class_name == "book"]
        assert len(books) == 2 and books[0].centroid[2] < books[1].centroid[2]

    def test_threshold_is_strict(self):
        vmap = wall_map(np.full((8, 8), MUG))  # seen once: probability 0.5
        assert len(InstanceExtractor(threshold=0.4)(vmap).instances) == 1
        assert len(InstanceExtractor(threshold=0.5)(vmap).instances) == 0

    def test_only_the_asked_classes(self):
        vmap = wall_map(np.zeros((8, 8), dtype=np.int64))  # all structure
        assert InstanceExtractor()(vmap).instances == ()
        assert len(InstanceExtractor(classes=("structure",))(vmap).instances) == 1

    def test_observed_keys_are_every_voxel(self):
        vmap = wall_map(np.full((8, 8), MUG))
        np.testing.assert_array_equal(InstanceExtractor()(vmap).observed_keys, vmap.keys.numpy())

    @pytest.mark.parametrize(
        "options, match",
        [
            ({"classes": ("unicorn",)}, "unknown"),
            ({"classes": ()}, "non-empty"),
            ({"threshold": 1.0}, "threshold must be"),
            ({"min_voxels": 1.5}, "min_voxels"),
        ],
    )
    def test_validation(self, options, match):
        with pytest.raises(ValueError, match=match):
            InstanceExtractor(**options)

    def test_the_map_needs_every_class(self):
        with pytest.raises(ValueError, match="classes of envs.CLASSES"):
            InstanceExtractor()(SemanticVoxelMap(num_classes=3))


def test_map_instances_from_voxels(grid):
    observed = MapInstances.from_voxels(grid, (), [[0, 0, 2], [0, 0, 1], [0, 0, 2]])
    np.testing.assert_array_equal(observed.observed_keys, [1, 2])
