"""RoomR episodes: which objects move, which openable changes, where the agent starts.

Episode ``i`` of a scene follows RoomR: ``opened = i odd and the scene has
openables``, ``moved = (1 - opened) + i // 10``. A draw is kept only if
exactly the changed objects fail the pose-equality test and each changed
object is visible from some reachable pose in both phases (and its goal
from some reachable pose in the unshuffle, so it can be put back);
otherwise the next sub-seed is tried.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np

from envs import metrics as M
from envs.poses import ObjectPose
from envs.scenes.layout import ROOM_TYPES, Placement, SceneSpec, make_scene, sample_placement
from envs.sim.camera import Camera
from envs.sim.world import World

__all__ = ["EPISODES_PER_SCENE", "Task", "make_task"]

EPISODES_PER_SCENE = 50
MAX_ATTEMPTS = 60


@dataclass(frozen=True)
class Task:
    """One two-phase episode.

    Args:
        room_type: the room type.
        scene_seed: the scene's seed (``make_scene(room_type, scene_seed)``).
        episode_index: RoomR's episode index ``i``, any non-negative integer.
        seed: the seed of everything drawn for this episode.
        start_cell: the agent's start cell ``(i, j)`` on the grid, both phases.
        start_yaw_index: start heading in quarter turns from +x.
        start_placements: every pickupable's placement at the unshuffle start.
        start_openness: every openable's openness at the unshuffle start.
        moved: names of the moved pickupables.
        opened: names of the openables whose openness changed.
    """

    room_type: str
    scene_seed: int
    episode_index: int
    seed: int
    start_cell: tuple[int, int]
    start_yaw_index: int
    start_placements: tuple[Placement, ...]
    # Left out of the hash (a dict has none); equality still compares it.
    start_openness: dict[str, float] = field(hash=False)
    moved: tuple[str, ...]
    opened: tuple[str, ...]

    @property
    def scene(self) -> SceneSpec:
        return make_scene(self.room_type, self.scene_seed)

    @property
    def goal_placements(self) -> tuple[Placement, ...]:
        return self.scene.placements

    @property
    def goal_openness(self) -> dict[str, float]:
        return self.scene.openness

    @cached_property
    def goal_poses(self) -> list[ObjectPose]:
        """Scored goal poses: pickupables then openables, the simulator's order."""
        return _poses(self.scene, self.goal_placements, self.goal_openness)

    @cached_property
    def start_poses(self) -> list[ObjectPose]:
        """Scored poses at the unshuffle's start (the shuffled room), in goal_poses' order."""
        return _poses(self.scene, self.start_placements, self.start_openness)

    @property
    def changed(self) -> tuple[str, ...]:
        return self.moved + self.opened


def _poses(scene: SceneSpec, placements, openness) -> list[ObjectPose]:
    objects = [
        ObjectPose(o.name, o.object_type, pl.position, pl.quaternion(), o.half_extents, None, True)
        for o, pl in zip(scene.objects, placements, strict=True)
    ]
    return objects + [
        ObjectPose(
            f.name, f.object_type, (f.x, f.y, f.z), (0, 0, 0, 1), None, openness[f.name], False
        )
        for f in scene.openables()
    ]


@lru_cache(maxsize=1)
def _checker() -> World:
    """The process's geometry world used to validate tasks (never rendered)."""
    return World(Camera(224, 224, 90.0))


def make_task(room_type: str, scene_seed: int, episode_index: int) -> Task:
    """The RoomR episode ``episode_index`` of scene ``(room_type, scene_seed)``.

    Args:
        room_type: one of ``envs.ROOM_TYPES``.
        scene_seed: any non-negative integer.
        episode_index: any non-negative integer (RoomR uses 0..49).

    Returns:
        The :class:`Task`; the same arguments always give the same task.

    Raises:
        ValueError: on an unknown room type or negative indices.

    Examples:
        >>> task = make_task("bathroom", 0, 12)
        >>> len(task.changed)
        2
    """
    if room_type not in ROOM_TYPES:
        raise ValueError(f"unknown room_type {room_type!r}; valid: {', '.join(ROOM_TYPES)}")
    for name, value in (("scene_seed", scene_seed), ("episode_index", episode_index)):
        if isinstance(value, bool) or int(value) != value or value < 0:
            raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
    return _make_task_cached(room_type, int(scene_seed), int(episode_index))


@lru_cache(maxsize=4096)
def _make_task_cached(room_type: str, scene_seed: int, episode_index: int) -> Task:
    scene = make_scene(room_type, scene_seed)
    world = _checker()
    world.load(scene)
    opened = episode_index % 2 == 1 and bool(scene.openables())
    moved = (1 - int(opened)) + episode_index // 10
    for attempt in range(MAX_ATTEMPTS):
        seed = int(
            np.random.SeedSequence(
                [scene_seed, episode_index, ROOM_TYPES.index(room_type), attempt]
            ).generate_state(1)[0]
        )
        task = _draw(scene, world, room_type, scene_seed, episode_index, seed, moved, opened)
        if task is not None and _valid(task, world):
            return task
    raise RuntimeError(f"no valid task for {room_type} scene {scene_seed} episode {episode_index}")


def _draw(scene, world, room_type, scene_seed, episode_index, seed, moved, opened) -> Task | None:
    rng = np.random.default_rng(seed)
    openness = dict(scene.openness)
    changed_openables: tuple[str, ...] = ()
    if opened:
        f = scene.openables()[int(rng.integers(len(scene.openables())))]
        openness[f.name] = _changed_openness(openness[f.name], rng)
        changed_openables = (f.name,)
    placements = list(scene.placements)
    chosen = rng.choice(len(scene.objects), size=min(moved, len(scene.objects)), replace=False)
    for k in chosen:
        others = [o for m, o in enumerate(scene.objects) if m != k]
        current = [pl for m, pl in enumerate(placements) if m != k]
        new = sample_placement(
            scene,
            scene.objects[k],
            current,
            others,
            rng,
            avoid=list(scene.placements),
            tries=60,
            floor=True,
        )
        if new is None:
            return None
        placements[k] = new
    world.set_state(tuple(placements), openness)
    both = world.free & _goal_free(world, scene)
    cells = np.argwhere(both)
    if len(cells) == 0:
        return None
    i, j = cells[int(rng.integers(len(cells)))]
    return Task(
        room_type, scene_seed, episode_index, seed, (int(i), int(j)), int(rng.integers(4)),
        tuple(placements), openness, tuple(scene.objects[k].name for k in sorted(chosen)),
        changed_openables,
    )  # fmt: skip


def _goal_free(world: World, scene: SceneSpec) -> np.ndarray:
    current_placements, current_openness = list(world.placements), dict(world.openness)
    world.set_state(scene.placements, scene.openness)
    free = world.free.copy()
    world.set_state(tuple(current_placements), current_openness)
    return free


def _changed_openness(value: float, rng: np.random.Generator) -> float:
    """A new openness at least 0.3 away (RoomR: a change larger than 0.2)."""
    low, high = max(value - 0.3, 0.0), max(1.0 - (value + 0.3), 0.0)
    draw = rng.uniform(0, low + high)
    return float(draw if draw < low else value + 0.3 + (draw - low))


def _valid(task: Task, world: World) -> bool:
    scene = task.scene
    start = task.start_poses
    if sorted(M.misplaced_names(task.goal_poses, start)) != sorted(task.changed):
        return False
    names = [o.name for o in scene.objects]
    openable_names = [f.name for f in scene.openables()]
    for state, placements, openness in (
        ("goal", scene.placements, scene.openness),
        ("start", task.start_placements, task.start_openness),
    ):
        world.set_state(placements, openness)
        reachable = world.reachable(*task.start_cell)
        if not reachable.any():
            return False
        for name in task.moved:
            k = names.index(name)
            if not world.interactable_poses(
                world.sample_points(k), reachable, target=world.body_of_object(k), first_only=True
            ):
                return False
            if state == "start":
                world.hold(k)  # the goal must be visible with the object out of the way
                ok = world.interactable_poses(
                    world.sample_points(k, scene.placements[k]),
                    reachable,
                    target=None,
                    first_only=True,
                )
                world.place(k, placements[k])
                if not ok:
                    return False
        for name in task.opened:
            k = openable_names.index(name)
            if not world.interactable_poses(
                world.openable_points(k),
                reachable,
                target=world.body_of_openable(k),
                distance="nearest",
                first_only=True,
            ):
                return False
    return True
