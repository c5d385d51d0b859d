"""The two-phase rearrangement simulator: RoomR's rules on a pybullet room.

:class:`RearrangeSim` is the one core every adapter (torchrl, gymnasium)
wraps: it owns the rules, the rewards and the metrics. It speaks numpy
dicts; it imports nothing from torch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from envs import metrics as M
from envs.classes import CLASS_INDEX, CLASSES
from envs.poses import ObjectPose
from envs.sim.actions import ACTIONS, action_index
from envs.sim.camera import FAR, Camera
from envs.sim.world import CAMERA_HEIGHTS, RENDERERS, VISIBILITY_DISTANCE, AgentPose, World

__all__ = ["MAX_OBJECTS", "MAX_OPENABLES", "ObservationField", "RearrangeSim"]

MAX_OBJECTS = 40
MAX_OPENABLES = 8
MOVES = {
    "move_ahead": 0,
    "move_left": 1,
    "move_back": 2,
    "move_right": 3,
}  # quarter turns from heading
STEPS = ((1, 0), (0, 1), (-1, 0), (0, -1))  # grid step per heading index
_INT_LIMIT = 2**31 - 1  # ids and cells are C ints in pybullet
_POSE_LIMIT = 16.0  # |relative x, y| in metres (rooms are at most 8 m a side), |angles| < pi
_POSITION_LIMIT = 64.0  # metres: every room, and the spot where a held object's body waits


@dataclass(frozen=True)
class ObservationField:
    """Shape, dtype and bounds of one observation entry; adapters build their specs from it.

    Args:
        shape: the array's shape (``()`` for a scalar).
        dtype: the numpy dtype.
        low: the smallest value.
        high: the largest value.
    """

    shape: tuple[int, ...]
    dtype: np.dtype
    low: float
    high: float

    @property
    def adapter_shape(self) -> tuple[int, ...]:
        """The shape both env adapters give the entry: scalars become ``(1,)``."""
        return self.shape or (1,)


@dataclass
class _Episode:
    """Everything that changes during one episode."""

    task: object
    phase: int = 0
    agent: AgentPose | None = None
    steps: list[int] = field(default_factory=lambda: [0, 0])
    seen: set[str] = field(default_factory=set)
    seen_by_phase: tuple[set[str], set[str]] = field(default_factory=lambda: (set(), set()))
    visited: set[tuple[int, int]] = field(default_factory=set)
    reachable_cells: int = 0
    energy: float = 0.0
    start_poses: list = field(default_factory=list)
    toggles: dict[str, tuple[float, float]] = field(default_factory=dict)
    open_order: list[str] = field(default_factory=list)
    finished: bool = False
    metrics: dict[str, float] | None = None
    walkthrough_metrics: dict[str, float] | None = None


class RearrangeSim:
    """Walkthrough, then unshuffle: RoomR's two-phase task on a pybullet room.

    Args:
        width: image width in pixels (benchmark default 224).
        height: image height in pixels (benchmark default 224).
        fov_deg: vertical field of view in degrees (default 90).
        max_steps: step budgets ``(walkthrough, unshuffle)`` (RoomR: 250, 500).
        privileged: add ground-truth entries under ``obs["privileged"]``.
        renderer: ``"tiny"`` (TinyRenderer on the CPU, the default) or ``"egl"``
            (pybullet's EGL plugin; needs a GPU with EGL drivers).

    Examples:
        >>> from envs.tasks import make_task
        >>> sim = RearrangeSim(width=64, height=64)
        >>> obs = sim.reset(make_task("bathroom", 0, 0))
        >>> obs["rgb"].shape
        (64, 64, 3)
        >>> obs, reward, done, info = sim.step("rotate_left")
    """

    action_names: tuple[str, ...] = ACTIONS

    def __init__(
        self,
        *,
        width: int = 224,
        height: int = 224,
        fov_deg: float = 90.0,
        max_steps: tuple[int, int] = (250, 500),
        privileged: bool = False,
        renderer: str = "tiny",
    ):
        _check_int("width", width, 16, 1024)
        _check_int("height", height, 16, 1024)
        if not 10.0 <= float(fov_deg) <= 170.0:
            raise ValueError(f"fov_deg must be in [10, 170] degrees, got {fov_deg!r}")
        if len(tuple(max_steps)) != 2:
            raise ValueError(f"max_steps must be (walkthrough, unshuffle), got {max_steps!r}")
        for name, value in zip(("walkthrough", "unshuffle"), max_steps, strict=True):
            _check_int(f"max_steps[{name}]", value, 1, 100_000)
        self.camera = Camera(int(width), int(height), float(fov_deg))
        self.max_steps = tuple(int(v) for v in max_steps)
        self.privileged = bool(privileged)
        if renderer not in RENDERERS:
            raise ValueError(f"unknown renderer {renderer!r}; valid: {', '.join(RENDERERS)}")
        self.world = World(self.camera, renderer=renderer)
        self._episode: _Episode | None = None

    def close(self) -> None:
        """Release the pybullet client."""
        self.world.close()

    # -- public state --------------------------------------------------------------------------
    @property
    def task(self):
        return self._require_episode().task

    @property
    def phase(self) -> int:
        return self._require_episode().phase

    @property
    def agent(self) -> AgentPose:
        return self._require_episode().agent

    def changed_seen(self) -> tuple[int, int]:
        """Ground truth: how many of the shuffle's changed objects each phase has seen so far.

        For training rewards and evaluation only; agents must not read it.

        Raises:
            RuntimeError: before the first reset.
        """
        ep = self._require_episode()
        changed = set(ep.task.changed)
        walkthrough, unshuffle = (len(changed & seen) for seen in ep.seen_by_phase)
        return walkthrough, unshuffle

    def goal_poses(self) -> list[ObjectPose]:
        """Ground truth: every scored object's goal pose (the walkthrough's room).

        Pickupables then openables, the order of :meth:`start_poses`,
        :meth:`current_poses` and ``envs.metrics``. For evaluation, training labels
        and oracles only; agents must not read it.

        Raises:
            RuntimeError: before the first reset.

        Examples:
            >>> from envs import split_tasks
            >>> sim = RearrangeSim(width=32, height=32)
            >>> task = split_tasks("val")[0].make()
            >>> _ = sim.reset(task)
            >>> [p.name for p in sim.goal_poses()] == [p.name for p in sim.start_poses()]
            True
            >>> sim.close()
        """
        return list(self._require_episode().task.goal_poses)

    def start_poses(self) -> list[ObjectPose]:
        """Ground truth: every scored object's pose at the unshuffle's start (the shuffled room).

        As the simulator placed them once the unshuffle began; before that, the task's.

        Raises:
            RuntimeError: before the first reset.
        """
        ep = self._require_episode()
        return list(ep.start_poses if ep.phase else ep.task.start_poses)

    def current_poses(self) -> list[ObjectPose]:
        """Ground truth: every scored object's pose now; a held object is at the hand.

        Raises:
            RuntimeError: before the first reset.
        """
        self._require_episode()
        agent = self._episode.agent
        hand = agent.eye() + 0.4 * np.array([math.cos(agent.yaw), math.sin(agent.yaw), 0.0])
        return self.world.poses(hand=hand - (0, 0, 0.2))

    @property
    def steps_per_phase(self) -> tuple[int, int]:
        return tuple(self._require_episode().steps)

    @property
    def done(self) -> bool:
        return self._episode is not None and self._episode.finished

    # -- episode -------------------------------------------------------------------------------
    def reset(self, task) -> dict:
        """Start ``task``'s walkthrough and return the first observation."""
        world = self.world
        world.load(task.scene)
        world.set_state(task.goal_placements, task.goal_openness)
        ep = _Episode(task=task)
        ep.agent = AgentPose(*task.start_cell, task.start_yaw_index)
        ep.reachable_cells = int(world.reachable(*task.start_cell).sum())
        ep.visited.add(task.start_cell)
        self._episode = ep
        return self._observe(action_success=True)

    def step(self, action: int | str) -> tuple[dict, float, bool, dict]:
        """Apply one action.

        Args:
            action: an index into :attr:`action_names` or an action name.

        Returns:
            ``(obs, reward, done, info)``; ``done`` means the whole episode
            (both phases) is over, and then ``info["metrics"]`` holds the
            episode's metrics. ``info["phase"]`` is the phase the action was
            taken in; ``info["phase_done"]`` marks the step that ended the
            walkthrough: its ``info["phase"]`` is 0, its ``obs`` the unshuffle's
            first (``obs["phase"]`` 1).
            ``info["truncated"]`` is true when the unshuffle's step budget, not
            a ``done`` action, ended the episode.

        Raises:
            RuntimeError: when stepping a finished episode or before ``reset``.
            ValueError: for an unknown action.
        """
        ep = self._require_episode()
        if ep.finished:
            raise RuntimeError("the episode is finished; call reset(task) to start another")
        index = action_index(action)
        name = ACTIONS[index]
        ep.steps[ep.phase] += 1
        success, phase_over = self._apply(name)
        reward = self._reward_after(name, phase_over)
        info = {
            "action": name,
            "action_success": success,
            "phase": ep.phase,
            "phase_done": False,
            "truncated": False,
        }
        if phase_over and ep.phase == 0:
            self._begin_unshuffle()
            info["phase_done"] = True
        elif phase_over:
            ep.finished = True
            ep.metrics = self._final_metrics()
            info["metrics"] = ep.metrics
            info["truncated"] = name != "done"
        obs = self._observe(action_success=success)
        return obs, reward + self._sight_reward, ep.finished, info

    def observation_fields(self) -> dict[str, ObservationField | dict[str, ObservationField]]:
        """What :meth:`reset` and :meth:`step` return, entry by entry.

        Returns:
            ``rgb``, ``depth``, ``intrinsics``, ``pose``, ``phase``, ``held`` and
            ``action_success``, and with ``privileged=True`` a nested
            ``privileged`` dict of the ground-truth entries.

        Examples:
            >>> RearrangeSim(width=64, height=48).observation_fields()["rgb"].shape
            (48, 64, 3)
        """
        h, w = self.camera.height, self.camera.width
        last_class, f32 = float(len(CLASSES) - 1), np.dtype(np.float32)
        k_max = float(self.camera.intrinsics().max())
        fields = {
            "rgb": ObservationField((h, w, 3), np.dtype(np.uint8), 0, 255),
            "depth": ObservationField((h, w), f32, 0.0, FAR),
            "intrinsics": ObservationField((3, 3), f32, 0.0, k_max),
            "pose": ObservationField((5,), f32, -_POSE_LIMIT, _POSE_LIMIT),
            "phase": ObservationField((), np.dtype(np.int64), 0, 1),
            "held": ObservationField((), np.dtype(np.int64), -1, last_class),
            "action_success": ObservationField((), np.dtype(np.bool_), 0, 1),
        }
        if self.privileged:
            fields["privileged"] = _privileged_fields(h, w)
        return fields

    def episode_metrics(self) -> dict[str, float]:
        """RoomR metrics of the finished episode, walkthrough metrics included."""
        ep = self._require_episode()
        if not ep.finished:
            raise RuntimeError("the episode is not finished yet")
        return dict(ep.metrics)

    # -- rules ---------------------------------------------------------------------------------
    def _apply(self, name: str) -> tuple[bool, bool]:
        ep = self._episode
        budget_over = ep.steps[ep.phase] >= self.max_steps[ep.phase]
        if name == "done":
            return True, True
        success = self._act(name)
        return success, budget_over

    def _act(self, name: str) -> bool:
        ep = self._episode
        agent = ep.agent
        if name in MOVES:
            heading = (agent.yaw_index + MOVES[name]) % 4
            di, dj = STEPS[heading]
            i, j = agent.i + di, agent.j + dj
            nx, ny = self.world.free_shape
            if not (0 <= i < nx and 0 <= j < ny and self.world.free[i, j]):
                return False
            ep.agent = replace(agent, i=i, j=j)
            if ep.phase == 0:
                ep.visited.add((i, j))
            return True
        if name in ("rotate_left", "rotate_right"):
            ep.agent = replace(
                agent, yaw_index=(agent.yaw_index + (1 if name == "rotate_left" else -1)) % 4
            )
            return True
        if name in ("look_up", "look_down"):
            pitch = agent.pitch_index + (1 if name == "look_down" else -1)
            if not 0 <= pitch <= 3:
                return False
            ep.agent = replace(agent, pitch_index=pitch)
            return True
        if name in ("stand", "crouch"):
            standing = name == "stand"
            if agent.standing == standing:
                return False
            ep.agent = replace(agent, standing=standing)
            return True
        if ep.phase == 0:  # RoomR: no interaction during the walkthrough
            return False
        if name == "drop_held_object_with_snap":
            return self._drop()
        if name.startswith("pickup_"):
            return self._pickup(name.removeprefix("pickup_"))
        return self._open(name.removeprefix("open_by_type_"))

    def _pickup(self, object_type: str) -> bool:
        world = self.world
        if world.held is not None:
            return False
        agent = self._episode.agent
        eye = agent.eye()
        visible = world.visible_objects(agent)
        candidates = [k for k in visible if world.objects[k].object_type == object_type]
        if not candidates:
            return False
        nearest = min(
            candidates,
            key=lambda k: (
                np.linalg.norm(np.asarray(world.placements[k].position) - eye),
                world.objects[k].name,
            ),
        )
        world.hold(nearest)
        return True

    def _drop(self) -> bool:
        world, agent = self.world, self._episode.agent
        if world.held is None:
            return False
        index = world.held
        goal = self._episode.task.goal_placements[index]
        eye = agent.eye()
        points = world.sample_points(index, goal)
        near = np.linalg.norm(points[0] - eye) <= VISIBILITY_DISTANCE
        seen = self.camera.in_view(points, eye, agent.yaw, agent.pitch) & world.visible_points(
            eye, points, target=None
        )
        if near and seen.any():
            world.place(index, goal)
            return M.poses_equal(self._episode.task.goal_poses[index], world.object_pose(index))
        world.place(index, world.drop_point(agent, index))
        return False

    def _open(self, openable_type: str) -> bool:
        ep, world = self._episode, self.world
        visible = set(world.visible_openables(ep.agent))
        order = [
            name
            for name in ep.open_order
            if world.openables[self._openable_index(name)].object_type == openable_type
        ]
        changed = [n for n in order if abs(world.openness[n] - ep.task.goal_openness[n]) > 0.2]
        for name in changed + [n for n in order if n not in changed]:
            index = self._openable_index(name)
            if index not in visible:
                continue
            low, high = ep.toggles[name]
            target = high if abs(world.openness[name] - low) < 1e-9 else low
            previous = world.openness[name]
            world.set_open(name, target)
            agent = ep.agent
            if not world.free[agent.i, agent.j]:  # the door would hit the agent
                world.set_open(name, previous)
                return False
            return True
        return False

    def _openable_index(self, name: str) -> int:
        return next(k for k, f in enumerate(self.world.openables) if f.name == name)

    # -- phases, rewards, metrics ----------------------------------------------------------------
    def _begin_unshuffle(self) -> None:
        ep, world, task = self._episode, self.world, self._episode.task
        ep.walkthrough_metrics = M.walkthrough_metrics(
            seen=ep.seen,
            scored=self._scored_names(),
            visited_cells=len(ep.visited),
            reachable_cells=max(ep.reachable_cells, 1),
        )
        world.set_state(task.start_placements, task.start_openness)
        ep.phase = 1
        ep.agent = AgentPose(*task.start_cell, task.start_yaw_index)
        ep.start_poses = world.poses()
        ep.energy = M.total_energy(self.goal_poses(), ep.start_poses)
        rng = np.random.default_rng(task.seed)
        ep.toggles = {}
        for f in world.openables:
            start, goal = task.start_openness[f.name], task.goal_openness[f.name]
            ep.toggles[f.name] = (
                (start, goal) if abs(start - goal) > 1e-9 else (start, _other_openness(start, rng))
            )
        ep.open_order = [f.name for f in world.openables]
        rng.shuffle(ep.open_order)

    def _scored_names(self) -> list[str]:
        return [o.name for o in self.world.objects] + [f.name for f in self.world.openables]

    def _reward_after(self, name: str, phase_over: bool) -> float:
        ep = self._episode
        if ep.phase == 0:
            return self._walkthrough_reward(name)
        reward = 0.0
        if name.startswith(("pickup_", "drop_", "open_")):
            energy = M.total_energy(self.goal_poses(), self.current_poses())
            reward, ep.energy = ep.energy - energy, energy
        if phase_over:
            reward -= ep.energy
        return float(reward)

    def _walkthrough_reward(self, name: str) -> float:
        """RoomR's done bonus; sightings are paid as they happen (:meth:`_track_seen`)."""
        if name != "done":
            return 0.0
        fraction = len(self._episode.seen) / len(self._scored_names())
        return 5.0 * (fraction + float(fraction > 0.98)) if fraction > 0.5 else 0.0

    def _track_seen(self) -> float:
        """Note what is visible now in the phase's seen set; the walkthrough's sighting reward."""
        ep = self._episode
        objects, openables = self.world.visible(ep.agent)
        names = [self.world.objects[k].name for k in objects] + [
            self.world.openables[k].name for k in openables
        ]
        ep.seen_by_phase[ep.phase].update(names)
        if ep.phase:
            return 0.0
        before = len(ep.seen)
        ep.seen.update(names)
        return 5.0 * (len(ep.seen) - before) / len(self._scored_names())

    def _final_metrics(self) -> dict[str, float]:
        ep = self._episode
        metrics = M.rearrangement_metrics(self.goal_poses(), ep.start_poses, self.current_poses())
        seen = M.changed_seen_metrics(ep.seen_by_phase, changed=ep.task.changed)
        return {**metrics, **ep.walkthrough_metrics, **seen}

    # -- observations ----------------------------------------------------------------------------
    def _observe(self, *, action_success: bool) -> dict:
        ep = self._episode
        rgb, depth, seg = self.world.render(ep.agent)
        self._sight_reward = 0.0 if ep.finished else self._track_seen()
        held = (
            -1
            if self.world.held is None
            else CLASS_INDEX[self.world.objects[self.world.held].object_type]
        )
        obs = {
            "rgb": rgb,
            "depth": depth,
            "intrinsics": self.camera.intrinsics(),
            "pose": self._relative_pose(),
            "phase": np.int64(ep.phase),
            "held": np.int64(held),
            "action_success": np.bool_(action_success),
        }
        if self.privileged:
            obs["privileged"] = self._privileged(seg)
        return obs

    def _relative_pose(self) -> np.ndarray:
        ep = self._episode
        start = AgentPose(*ep.task.start_cell, ep.task.start_yaw_index)
        delta = ep.agent.eye()[:2] - start.eye()[:2]
        c, s = math.cos(start.yaw), math.sin(start.yaw)
        x, y = c * delta[0] + s * delta[1], -s * delta[0] + c * delta[1]
        yaw = (ep.agent.yaw - start.yaw + math.pi) % (2 * math.pi) - math.pi
        return np.array([x, y, CAMERA_HEIGHTS[ep.agent.standing], yaw, ep.agent.pitch], np.float32)

    def _privileged(self, seg: np.ndarray) -> dict:
        world = self.world
        n, m = len(world.objects), len(world.openables)
        positions = np.zeros((MAX_OBJECTS, 3), np.float32)
        goals = np.zeros((MAX_OBJECTS, 3), np.float32)
        classes = np.full(MAX_OBJECTS, -1, np.int64)
        positions[:n] = [world.placements[k].position for k in range(n)]
        goals[:n] = [pl.position for pl in self._episode.task.goal_placements]
        classes[:n] = [CLASS_INDEX[o.object_type] for o in world.objects]
        openness = np.full(MAX_OPENABLES, -1.0, np.float32)
        goal_openness = np.full(MAX_OPENABLES, -1.0, np.float32)
        openness[:m] = [world.openness[f.name] for f in world.openables]
        goal_openness[:m] = [self._episode.task.goal_openness[f.name] for f in world.openables]
        return {
            "semantic": world.built.class_lut[seg + 1],
            "instance": (seg + 1).astype(np.int64),
            "object_positions": positions,
            "object_goal_positions": goals,
            "object_classes": classes,
            "openness": openness,
            "goal_openness": goal_openness,
            "agent_cell": np.array([self._episode.agent.i, self._episode.agent.j], np.int64),
        }

    def _require_episode(self) -> _Episode:
        if self._episode is None:
            raise RuntimeError("no episode yet; call reset(task) first")
        return self._episode


def _privileged_fields(h: int, w: int) -> dict[str, ObservationField]:
    """The layout of :meth:`RearrangeSim._privileged`'s entries."""
    last_class, limit = float(len(CLASSES) - 1), _POSITION_LIMIT
    f32, i64 = np.dtype(np.float32), np.dtype(np.int64)
    return {
        "semantic": ObservationField((h, w), i64, 0, last_class),
        "instance": ObservationField((h, w), i64, 0, _INT_LIMIT),
        "object_positions": ObservationField((MAX_OBJECTS, 3), f32, -limit, limit),
        "object_goal_positions": ObservationField((MAX_OBJECTS, 3), f32, -limit, limit),
        "object_classes": ObservationField((MAX_OBJECTS,), i64, -1, last_class),
        "openness": ObservationField((MAX_OPENABLES,), f32, -1.0, 1.0),
        "goal_openness": ObservationField((MAX_OPENABLES,), f32, -1.0, 1.0),
        "agent_cell": ObservationField((2,), i64, 0, _INT_LIMIT),
    }


def _other_openness(value: float, rng: np.random.Generator) -> float:
    """RoomR's toggle partner of an unchanged openable: uniform on [0, o-0.2] U [o+0.2, 1]."""
    low, high = max(value - 0.2, 0.0), max(1.0 - (value + 0.2), 0.0)
    draw = rng.uniform(0, low + high)
    return float(draw if draw < low else value + 0.2 + (draw - low))


def _check_int(name: str, value, low: int, high: int) -> None:
    if isinstance(value, bool) or int(value) != value or not low <= int(value) <= high:
        raise ValueError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
