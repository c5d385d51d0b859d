"""Contradicted voxels: one map saw the place of another map's voxels without them."""

from __future__ import annotations

import numpy as np
import pytest

from mass_rl.rearrange import MapInstances, contradicted_voxels

TABLE = ((90, 90, 15), (111, 111, 16))  # a table top, layer 15


def seen(grid, *parts, instances=()):
    return MapInstances.from_voxels(grid, instances, np.vstack(parts))


class TestContradicted:
    def test_an_object_gone_from_the_table(self, grid, box, instance):
        mug = instance("mug", box((100, 100, 16), (102, 102, 18)))
        assert len(contradicted_voxels(mug, seen(grid, box(*TABLE)))) == mug.num_voxels

    def test_a_flat_object_in_the_table_layer(self, grid, box, instance):
        """A credit card shares the table top's layer; the other map saw that voxel as table."""
        card = instance("credit_card", box((100, 100, 15), (102, 101, 16)))
        assert len(contradicted_voxels(card, seen(grid, box(*TABLE)))) == 2

    def test_still_there_is_explained(self, grid, box, instance):
        mug = instance("mug", box((100, 100, 16), (102, 102, 18)))
        nudged = instance("mug", box((101, 100, 16), (103, 102, 18)))  # one voxel over
        other = seen(grid, box(*TABLE), nudged.voxels, instances=[nudged])
        assert len(contradicted_voxels(mug, other)) == 0
        assert len(contradicted_voxels(mug, other, tolerance=0)) == 4  # its i = 100 side

    def test_any_instance_of_the_class_explains(self, grid, box, instance):
        mug = instance("mug", box((100, 100, 16), (102, 102, 18)))
        other_mug = instance("mug", box((100, 100, 16), (102, 102, 18)), (0.1, 0.1, 0.9))
        other = seen(grid, box(*TABLE), other_mug.voxels, instances=[other_mug])
        assert len(contradicted_voxels(mug, other)) == 0

    def test_not_where_the_other_map_did_not_look(self, grid, box, instance):
        mug = instance("mug", box((100, 100, 16), (102, 102, 18)))
        half_table = box((90, 90, 15), (101, 111, 16))  # up to i = 100: the columns at 101 unseen
        assert len(contradicted_voxels(mug, seen(grid, half_table))) == 0

    def test_the_far_side_of_a_box_is_not_contradicted(self, grid, box, instance):
        """The other map saw the box's front (j = 104) and the table, not its back half."""
        whole = instance("box", box((100, 100, 16), (105, 105, 20)))
        front = whole.voxels[whole.voxels[:, 1] == 104]
        table = box(*TABLE)
        table = table[
            ~(
                (table[:, 0] >= 100)
                & (table[:, 0] < 105)
                & (table[:, 1] >= 100)
                & (table[:, 1] < 105)
            )
        ]
        other = seen(grid, table, front, instances=[instance("box", front)])
        assert len(contradicted_voxels(whole, other)) == 0

    def test_validation(self, grid, box, instance):
        mug = instance("mug", box((100, 100, 16), (102, 102, 18)))
        with pytest.raises(ValueError, match="tolerance"):
            contradicted_voxels(mug, seen(grid, box(*TABLE)), tolerance=-1)
