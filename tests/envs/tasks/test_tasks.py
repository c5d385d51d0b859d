"""RoomR episodes (envs.tasks.generate) and the canonical splits (envs.tasks.splits)."""

from __future__ import annotations

import pybullet as p
import pytest

from envs import metrics as M
from envs.poses import ObjectPose
from envs.scenes import ROOM_TYPES, make_scene
from envs.scenes import layout as layout_module
from envs.sim.camera import Camera
from envs.sim.world import VISIBILITY_DISTANCE, AgentPose, World
from envs.tasks import (
    EPISODES_PER_SCENE,
    SPLITS,
    Task,
    TaskKey,
    make_task,
    scene_seeds,
    split_tasks,
)
from envs.tasks import generate as generate_module

EPISODES = (0, 1, 9, 10, 11, 25, 49)
# (room_type, seed): scenes with openables, and one without (living rooms may have none)
WITH_OPENABLES = [("kitchen", 0), ("bathroom", 1), ("bedroom", 2)]
WITHOUT_OPENABLES = [("living_room", 5)]


def poses_of(task: Task, placements, openness) -> list[ObjectPose]:
    scene = task.scene
    objects = [
        ObjectPose(o.name, o.object_type, pl.position, pl.quaternion(), o.half_extents, None, True)
        for o, pl in zip(scene.objects, placements, strict=True)
    ]
    openables = [
        ObjectPose(
            f.name, f.object_type, (f.x, f.y, f.z), (0, 0, 0, 1), None, openness[f.name], False
        )
        for f in scene.openables()
    ]
    return objects + openables


@pytest.fixture(scope="module")
def world():
    w = World(Camera(32, 32, 90.0))
    yield w
    w.close()


def expected_counts(episode: int, has_openables: bool) -> tuple[int, int]:
    opened = int(episode % 2 == 1 and has_openables)
    return (1 - opened) + episode // 10, opened


class TestChangeCounts:
    def test_scene_choice(self):
        for room_type, seed in WITH_OPENABLES:
            assert make_scene(room_type, seed).openables()
        for room_type, seed in WITHOUT_OPENABLES:
            assert not make_scene(room_type, seed).openables()

    @pytest.mark.parametrize("episode", EPISODES)
    @pytest.mark.parametrize(("room_type", "seed"), WITH_OPENABLES + WITHOUT_OPENABLES)
    def test_roomr_counts(self, room_type, seed, episode):
        task = make_task(room_type, seed, episode)
        has_openables = bool(task.scene.openables())
        moved, opened = expected_counts(episode, has_openables)
        assert len(task.moved) == moved
        assert len(task.opened) == opened
        assert task.changed == task.moved + task.opened
        assert len(set(task.changed)) == len(task.changed)
        assert (task.room_type, task.scene_seed, task.episode_index) == (room_type, seed, episode)

    def test_total_changes_one_to_five(self):
        for episode in range(50):
            task = make_task("kitchen", 0, episode)
            assert len(task.changed) == 1 + episode // 10

    def test_changed_names_exist(self):
        task = make_task("bedroom", 2, 49)
        names = {o.name for o in task.scene.objects}
        openables = {f.name for f in task.scene.openables()}
        assert set(task.moved) <= names
        assert set(task.opened) <= openables


class TestChanges:
    @pytest.mark.parametrize("episode", EPISODES)
    @pytest.mark.parametrize(("room_type", "seed"), WITH_OPENABLES + WITHOUT_OPENABLES)
    def test_exactly_the_changed_objects_are_unequal(self, room_type, seed, episode):
        task = make_task(room_type, seed, episode)
        goal = task.goal_poses
        assert goal == poses_of(task, task.goal_placements, task.goal_openness)
        start = poses_of(task, task.start_placements, task.start_openness)
        for g, s in zip(goal, start, strict=True):
            changed = g.name in task.changed
            assert M.poses_equal(g, s) != changed, g.name
            # RoomR counts misplaced objects by energy > 0: the same set here
            assert (M.object_energy(g, s) > 0) == changed, g.name
        assert sorted(M.misplaced_names(goal, start)) == sorted(task.changed)

    @pytest.mark.parametrize("episode", (1, 11, 25, 49))
    def test_openness_changes_by_more_than_threshold(self, episode):
        task = make_task("kitchen", 0, episode)
        for name, goal in task.goal_openness.items():
            start = task.start_openness[name]
            assert 0.0 <= start <= 1.0
            if name in task.opened:
                assert abs(start - goal) > 0.2
            else:
                assert start == goal

    @pytest.mark.parametrize("episode", EPISODES)
    def test_unmoved_objects_keep_their_placement(self, episode):
        task = make_task("bathroom", 1, episode)
        for o, goal, start in zip(
            task.scene.objects, task.goal_placements, task.start_placements, strict=True
        ):
            if o.name not in task.moved:
                assert start == goal, o.name

    def test_goal_state_is_the_scene(self):
        task = make_task("living_room", 1, 3)
        scene = make_scene("living_room", 1)
        assert task.scene == scene
        assert task.goal_placements == scene.placements
        assert task.goal_openness == scene.openness

    @pytest.mark.parametrize(
        ("room_type", "seed", "episode"), [("kitchen", 0, 49), ("bedroom", 2, 40)]
    )
    def test_moved_objects_rest_on_something_and_penetrate_nothing(
        self, world, room_type, seed, episode
    ):
        task = make_task(room_type, seed, episode)
        scene = task.scene
        world.load(scene)
        world.set_state(task.start_placements, task.start_openness)
        heights = {0.0} | {s.z for s in scene.surfaces()}
        for name in task.moved:
            k = [o.name for o in scene.objects].index(name)
            o, pl = scene.objects[k], task.start_placements[k]
            assert any(abs(pl.position[2] - o.half_extents[2] - h) < 1e-6 for h in heights), name
            body = world.body_of_object(k)
            for other in range(p.getNumBodies(physicsClientId=world.client)):
                if other == body:
                    continue
                pts = p.getClosestPoints(body, other, 0.0, physicsClientId=world.client)
                depth = min((q[8] for q in pts), default=0.0)
                assert depth > -5e-3, (name, world.built.body_names[other], depth)


class TestReachability:
    @pytest.mark.parametrize("episode", EPISODES)
    @pytest.mark.parametrize(("room_type", "seed"), WITH_OPENABLES + WITHOUT_OPENABLES)
    def test_start_cell_free_in_both_phases(self, world, room_type, seed, episode):
        task = make_task(room_type, seed, episode)
        world.load(task.scene)
        assert 0 <= task.start_yaw_index < 4
        for placements, openness in (
            (task.goal_placements, task.goal_openness),
            (task.start_placements, task.start_openness),
        ):
            world.set_state(placements, openness)
            assert world.free[task.start_cell]
            assert world.reachable(*task.start_cell).sum() > 1

    @pytest.mark.parametrize(
        ("room_type", "seed", "episode"),
        [("kitchen", 0, 11), ("bedroom", 2, 25), ("bathroom", 1, 49), ("living_room", 5, 20)],
    )
    def test_changed_objects_visible_in_both_phases(self, world, room_type, seed, episode):
        """Each changed object is visible (the simulator's rule) from a reachable pose in both
        phases, and a moved object's goal can be seen in the unshuffle to put it back."""
        task = make_task(room_type, seed, episode)
        scene = task.scene
        world.load(scene)
        names = [o.name for o in scene.objects]
        openable_names = [f.name for f in scene.openables()]
        for phase, placements, openness in (
            ("walkthrough", task.goal_placements, task.goal_openness),
            ("unshuffle", task.start_placements, task.start_openness),
        ):
            world.set_state(placements, openness)
            reachable = world.reachable(*task.start_cell)
            for name in task.moved:
                k = names.index(name)
                candidates = world.interactable_poses(
                    world.sample_points(k), reachable, target=world.body_of_object(k)
                )
                assert any(k in world.visible(pose)[0] for pose in candidates), (phase, name)
                if phase == "unshuffle":
                    world.hold(k)
                    goal = world.interactable_poses(
                        world.sample_points(k, task.goal_placements[k]),
                        reachable,
                        target=None,
                        first_only=True,
                    )
                    world.place(k, placements[k])
                    assert goal, (phase, name, "goal")
            for name in task.opened:
                m = openable_names.index(name)
                poses = (
                    AgentPose(int(i), int(j), yaw, pitch, standing)
                    for i, j in zip(*reachable.nonzero(), strict=True)
                    for standing in (True, False)
                    if world.openable_distance(m, AgentPose(int(i), int(j), 0, 1, standing).eye())
                    <= VISIBILITY_DISTANCE
                    for yaw in range(4)
                    for pitch in range(4)
                )
                assert any(m in world.visible(pose)[1] for pose in poses), (phase, name)


class TestDeterminism:
    def test_same_arguments_same_task(self):
        first = make_task("bedroom", 3, 21)
        make_task("kitchen", 1, 30)  # other work in between (shared checker world state)
        make_task("bathroom", 2, 7)
        generate_module._make_task_cached.cache_clear()
        layout_module._make_scene_cached.cache_clear()
        again = make_task("bedroom", 3, 21)
        assert again is not first
        assert again == first
        # Equal tasks and scenes hash alike: usable as dict keys and in sets.
        assert hash(again) == hash(first) and hash(again.scene) == hash(first.scene)
        assert len({first, again, make_task("bedroom", 3, 22)}) == 2

    def test_different_episodes_differ(self):
        a, b = make_task("kitchen", 2, 0), make_task("kitchen", 2, 2)
        assert (a.seed, a.start_placements) != (b.seed, b.start_placements)

    def test_arbitrary_seed(self):
        task = make_task("kitchen", 9999, 13)
        assert task.scene_seed == 9999
        assert len(task.changed) == 2
        large = make_task("bathroom", 123456, 0)
        assert len(large.moved) == 1


class TestBadInput:
    def test_unknown_room_type(self):
        with pytest.raises(ValueError) as err:
            make_task("garage", 0, 0)
        for name in ROOM_TYPES:
            assert name in str(err.value)

    @pytest.mark.parametrize(("seed", "episode"), [(-1, 0), (0, -1), (True, 0), (0, 1.5)])
    def test_bad_indices(self, seed, episode):
        with pytest.raises(ValueError):
            make_task("kitchen", seed, episode)

    def test_unknown_split(self):
        with pytest.raises(ValueError) as err:
            split_tasks("dev")
        for name in ("train", "val", "test"):
            assert name in str(err.value)
        with pytest.raises(ValueError):
            scene_seeds("dev")


class TestSplits:
    @pytest.mark.parametrize(
        ("split", "episodes", "scenes"),
        [("train", 4000, 80), ("val", 1000, 20), ("test", 1000, 20)],
    )
    def test_sizes(self, split, episodes, scenes):
        keys = split_tasks(split)
        assert len(keys) == episodes
        assert len(scene_seeds(split)) == scenes
        assert len({(k.room_type, k.scene_seed) for k in keys}) == scenes
        assert all(isinstance(k, TaskKey) and k.split == split for k in keys)

    @pytest.mark.parametrize("split", ["train", "val", "test"])
    def test_per_room_type(self, split):
        per_type = {"train": 20, "val": 5, "test": 5}[split]
        seeds = scene_seeds(split)
        for room_type in ROOM_TYPES:
            assert len([s for r, s in seeds if r == room_type]) == per_type

    @pytest.mark.parametrize("split", ["train", "val", "test"])
    def test_every_scene_has_fifty_episodes(self, split):
        keys = split_tasks(split)
        per_scene: dict = {}
        for k in keys:
            per_scene.setdefault((k.room_type, k.scene_seed), set()).add(k.episode_index)
        assert EPISODES_PER_SCENE == 50
        assert all(v == set(range(50)) for v in per_scene.values())

    def test_scene_seeds_disjoint(self):
        sets = {s: set(scene_seeds(s)) for s in SPLITS}
        assert not sets["train"] & sets["val"]
        assert not sets["train"] & sets["test"]
        assert not sets["val"] & sets["test"]

    def test_ids_unique(self):
        ids = [k.id for s in SPLITS for k in split_tasks(s)]
        assert len(ids) == len(set(ids)) == 6000

    def test_fixed_order(self):
        assert split_tasks("val") == split_tasks("val")
        keys = split_tasks("val")
        # the order spreads over scenes: the first 20 tasks are not one scene's
        assert len({(k.room_type, k.scene_seed) for k in keys[:20]}) > 5

    def test_key_makes_its_task(self):
        key = split_tasks("test")[0]
        task = key.make()
        assert (task.room_type, task.scene_seed, task.episode_index) == (
            key.room_type,
            key.scene_seed,
            key.episode_index,
        )
        assert key.id == f"test/{key.room_type}/{key.scene_index}/{key.episode_index}"
        assert 0 <= key.scene_index < 5

    def test_generate_some_tasks(self):
        """Generation works for a split's first tasks (timing belongs to benchmarks/)."""
        for key in split_tasks("val")[:20]:
            task = key.make()
            counts = expected_counts(key.episode_index, bool(task.scene.openables()))
            assert (len(task.moved), len(task.opened)) == counts
