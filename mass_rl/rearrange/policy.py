"""The rearrangement policy: put back what the map comparison flagged (paper, Algorithm 1, end).

For each disagreement, in an order that avoids conflicts, the policy walks
to a pose that sees the object within reach, picks it up and checks that it
is held, walks to a pose that sees its goal within reach, drops it with snap
and checks the result; an openable is reached and toggled once. A failed
pickup is retried from another viewpoint; after a failed drop (the object
falls by the agent) it is picked up again and dropped from another
viewpoint of the goal; each a bounded number of times. Every disagreement
ends with an :class:`RearrangementOutcome`.

Objects of one class are easy to confuse, for the map comparison as for
the benchmark's ``pickup_<T>`` (the nearest visible object of type ``T``).
So a pickup is made from where the object is nearer than every other
instance of its class in the map, and a drop that fails also tries the
goals of the other moves of the class, once each: look-alikes matched
crosswise still end up where they belong. After the last failed drop the
object is carried back to where it was found and dropped there: should it
snap (``"returned"``), it had been in place all along and the disagreement
was false; otherwise it is left there, so that the next fixes start
empty-handed.

The policy is written as generators that yield action names and receive the
observation each action produced (``yield from`` composes the steps), so a
whole fix reads top to bottom like the procedure above.
"""

from __future__ import annotations

from collections.abc import Generator, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from envs.sim.world import PITCHES
from mass_rl.mapping import SemanticVoxelMap
from mass_rl.navigation import PathFollower, Viewpoint, in_sight, viewpoints
from mass_rl.rearrange.disagreement import Disagreement
from mass_rl.rearrange.instances import Instance

__all__ = ["RearrangementOutcome", "RearrangementPolicy", "conflict_free_order"]

Status = Literal[
    "placed",
    "returned",
    "drop_failed",
    "pickup_failed",
    "object_unreachable",
    "goal_unreachable",
    "toggled",
    "toggle_failed",
    "out_of_time",
]
Actions = Generator[str, Mapping, bool]


@dataclass(frozen=True)
class RearrangementOutcome:
    """How fixing one disagreement went.

    Args:
        disagreement: what was to be fixed.
        status: ``"placed"`` / ``"toggled"`` when the simulator reported
            success; ``"returned"`` when the object snapped back where it
            was found (it was in place: a false disagreement); otherwise the
            step that failed.
        attempts: pickups (or toggles) tried.
    """

    disagreement: Disagreement
    status: Status
    attempts: int

    def to_dict(self) -> dict:
        """JSON-able: the disagreement's summary, the status and the attempts."""
        return {**self.disagreement.to_dict(), "status": self.status, "attempts": self.attempts}


def conflict_free_order(disagreements: Sequence[Disagreement], *, clearance: float = 0.3) -> list:
    """Moves whose goal another moved object occupies go after that object.

    Openables come last (an open door may block a path that carrying needs).
    A cycle of occupied goals (two objects swapped) keeps the input order.

    Args:
        disagreements: the detected disagreements.
        clearance: keyword-only; a goal within this many metres of another
            object's current place counts as occupied by it.

    Returns:
        The disagreements, reordered.
    """
    moves = [d for d in disagreements if d.kind == "moved"]
    order: list[Disagreement] = []
    waiting = list(moves)
    while waiting:
        free = [
            d
            for d in waiting
            if not any(
                o is not d and np.linalg.norm(d.goal - o.current) < clearance for o in waiting
            )
        ]
        first = free[0] if free else waiting[0]
        order.append(first)
        waiting.remove(first)
    return order + [d for d in disagreements if d.kind != "moved"]


class RearrangementPolicy:
    """Turns disagreements into RoomR actions, checking every result.

    Args:
        follower: walks the agent to viewpoints (its traversability is kept
            current by the agent).
        max_attempts: keyword-only; pickups (and drops) tried per object, each
            from another viewpoint.
        reach: keyword-only; how near the eye goes to an object or goal,
            metres. RoomR interacts within 1.5 m of the true object; the
            default 1.2 leaves room for the map's error in where it is.

    Examples:
        >>> from mass_rl.navigation import LatticePlanner, Traversability
        >>> policy = RearrangementPolicy(PathFollower(LatticePlanner(Traversability())))
        >>> policy.observe({"pose": [0.0] * 5, "action_success": True, "held": -1})
        >>> next(policy.run([]), "finished")
        'finished'
    """

    def __init__(self, follower: PathFollower, *, max_attempts: int = 2, reach: float = 1.2):
        if int(max_attempts) < 1:
            raise ValueError(f"max_attempts must be >= 1, got {max_attempts!r}")
        self.follower = follower
        self.max_attempts = int(max_attempts)
        self.reach = float(reach)
        self.outcomes: list[RearrangementOutcome] = []
        self._obs: Mapping | None = None
        self._sight_map: SemanticVoxelMap | None = None
        self._attempts = 0  # pickups or toggles tried for the disagreement being fixed

    def run(
        self,
        disagreements: Sequence[Disagreement],
        *,
        instances: Sequence[Instance] = (),
        vmap: SemanticVoxelMap | None = None,
    ) -> Generator[str, Mapping, None]:
        """Fix ``disagreements`` in :func:`conflict_free_order`.

        Call :meth:`observe` with the current observation first. The generator
        yields action names; send it the observation each produced.
        :attr:`outcomes` gets one result per disagreement as each finishes.

        Args:
            disagreements: what to fix.
            instances: keyword-only; every instance of the unshuffle map. RoomR's
                ``pickup_<T>`` takes the nearest visible object of type ``T``, so
                a pickup is made from where the object is nearer than any
                other instance of its class.
            vmap: keyword-only; the current map: viewpoints whose line of sight
                to the object or goal crosses its occupied voxels come last
                (:func:`~mass_rl.navigation.in_sight`).
        """
        self.outcomes = []
        self._sight_map = vmap
        for d in conflict_free_order(disagreements):
            self._attempts = 0
            if d.kind == "openness":
                status = yield from self._toggle(d)
            else:
                look_alikes = [o.goal for o in _moves_of_class(disagreements, d) if o is not d]
                status = yield from self._move(d, _rivals(d, instances), look_alikes)
            self.outcomes.append(RearrangementOutcome(d, status, self._attempts))

    def observe(self, obs: Mapping) -> None:
        """Give the policy the observation before its first action."""
        self._obs = obs

    def _move(
        self, d: Disagreement, rivals: np.ndarray, look_alikes: Sequence[np.ndarray]
    ) -> Generator[str, Mapping, Status]:
        tried: set = set()
        for _ in range(self.max_attempts):
            if not (yield from self._go_to(d.current, avoid=tried, rivals=rivals)):
                return "pickup_failed" if tried else "object_unreachable"
            tried.add(self.follower.target.cell)
            self._attempts += 1
            obs = yield from self._do(f"pickup_{d.class_name}")
            if _holds(obs, d):
                break
        else:
            return "pickup_failed"
        return (yield from self._place(d, look_alikes))

    def _place(
        self, d: Disagreement, look_alikes: Sequence[np.ndarray]
    ) -> Generator[str, Mapping, Status]:
        """Drop the held object at its goal; after a failed drop (the object falls by the
        agent) pick it up again and try another goal or another viewpoint.

        The goals of the other moves of the class (``look_alikes``) are tried
        once each after the first failure: two objects that look alike may
        have been matched crosswise, and the snap only takes an object's own goal.
        """
        others = list(enumerate(look_alikes, start=1))
        goals = [(0, d.goal), *others, *[(0, d.goal)] * (self.max_attempts - 1)]
        tried: dict[int, set] = {}  # viewpoint cells, per goal
        dropped = False
        for attempt, (which, goal) in enumerate(goals):
            avoid = tried.setdefault(which, set())
            if not (yield from self._go_to(goal, avoid=avoid)):
                if attempt == 0:
                    break
                continue
            avoid.add(self.follower.target.cell)
            obs = yield from self._do("drop_held_object_with_snap")
            if _success(obs):
                return "placed"
            dropped = True
            if attempt + 1 == len(goals) or not (yield from self._pick_up_fallen(d)):
                break
        if (yield from self._put_back(d)):
            return "returned"
        if _holding(self._obs):  # let go here: the next fixes need free hands
            yield from self._do("drop_held_object_with_snap")
        return "drop_failed" if dropped else "goal_unreachable"

    def _put_back(self, d: Disagreement) -> Generator[str, Mapping, bool]:
        """Drop the object where it was picked up; did it snap there?

        It snaps only at its own goal: so when a flagged object was in place
        all along (a false disagreement), this undoes the pickup instead of
        leaving it misplaced by the agent.
        """
        if not (_holding(self._obs) or (yield from self._pick_up_fallen(d))):
            return False
        if not (yield from self._go_to(d.current)):
            return False
        return _success((yield from self._do("drop_held_object_with_snap")))

    def _pick_up_fallen(self, d: Disagreement) -> Generator[str, Mapping, bool]:
        """Pick a dropped object up again, looking further down until it is in view (it
        fell at most half a metre ahead: maybe below the view that aimed at its goal)."""
        obs = yield from self._do(f"pickup_{d.class_name}")
        while not _holds(obs, d) and _pitch_index(obs) < len(PITCHES) - 1:
            yield from self._do("look_down")
            obs = yield from self._do(f"pickup_{d.class_name}")
        return _holds(obs, d)

    def _toggle(self, d: Disagreement) -> Generator[str, Mapping, Status]:
        if not (yield from self._go_to(d.current)):
            return "object_unreachable"
        self._attempts += 1
        obs = yield from self._do(f"open_by_type_{d.class_name}")
        return "toggled" if _success(obs) else "toggle_failed"

    def _go_to(
        self, point: np.ndarray, *, avoid: set = frozenset(), rivals: np.ndarray | None = None
    ) -> Actions:
        """Walk to the nearest viewpoint of ``point`` on a cell not in ``avoid``; arrived?

        Viewpoints are tried in tiers, each only if no viewpoint of the tiers
        before it can be reached: with ``rivals`` (``(R, 3)`` points), those
        nearer to ``point`` than to every rival come first (a pickup takes the
        nearest object of the type); within that, those in sight of it in the
        run's map (if any).
        """
        point = np.asarray(point, dtype=float)
        views = [v for v in viewpoints(point, max_distance=self.reach) if v.cell not in avoid]
        rank = np.zeros(len(views), dtype=int)
        if rivals is not None and len(rivals):
            rank += 2 * np.array([_nearer_than_rivals(v, point, rivals) for v in views], int)
        if self._sight_map is not None and views:
            rank += in_sight(self._sight_map, views, point)
        for tier in sorted(set(rank.tolist()), reverse=True):
            goals = [v for v, r in zip(views, rank, strict=True) if r == tier]
            self.follower.set_goals(goals)
            while (action := self.follower.act(self._obs)) is not None:
                yield from self._do(action)
            if self.follower.arrived:
                return True
        return False

    def _do(self, action: str) -> Generator[str, Mapping, Mapping]:
        """Yield one action; the observation it produced."""
        self._obs = yield action
        return self._obs


def _moves_of_class(disagreements: Sequence[Disagreement], d: Disagreement) -> list[Disagreement]:
    """The ``"moved"`` disagreements of ``d``'s class (``d`` included if it is one)."""
    return [o for o in disagreements if o.kind == "moved" and o.class_index == d.class_index]


def _rivals(d: Disagreement, instances: Sequence[Instance]) -> np.ndarray:
    """``(R, 3)`` centroids of the other unshuffle instances of ``d``'s class."""
    own = d.match.unshuffle
    points = [i.centroid for i in instances if i.class_index == d.class_index and i is not own]
    return np.asarray(points, dtype=float).reshape(-1, 3)


def _nearer_than_rivals(view: Viewpoint, point: np.ndarray, rivals: np.ndarray) -> bool:
    eye = view.eye()
    return bool(np.linalg.norm(point - eye) < np.linalg.norm(rivals - eye, axis=1).min())


def _pitch_index(obs: Mapping) -> int:
    pitch = float(np.asarray(obs["pose"], dtype=float)[4])
    return int(np.argmin(np.abs(np.asarray(PITCHES) - pitch)))


def _held(obs: Mapping) -> int:
    """The class index of the held object, -1 for none."""
    return int(np.asarray(obs["held"]).reshape(()))


def _holding(obs: Mapping) -> bool:
    return _held(obs) >= 0


def _holds(obs: Mapping, d: Disagreement) -> bool:
    return _held(obs) == d.class_index


def _success(obs: Mapping) -> bool:
    return bool(np.asarray(obs["action_success"]).reshape(()))
