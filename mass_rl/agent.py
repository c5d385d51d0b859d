"""MassAgent: the method end to end (paper, Section 3, Algorithm 1).

Each step the agent segments the observation, fuses it into the current
phase's :class:`~mass_rl.mapping.SemanticVoxelMap` and refreshes the
traversability it plans on. The maps are kept by a
:class:`~mass_rl.transforms.SemanticMapTransform`: the agent's own, driven a
frame at a time over the numpy simulator, or the torchrl env's (``maps=``), so
evaluation and the torchrl envs build their maps with the same code. Its
plan, one generator that yields action names:

1. walkthrough: explore with the search policy (a navigation goal at a time,
   a look around at each), building map m0; then ``done``;
2. unshuffle: explore again, building m1;
3. compare m0 and m1 (:class:`~mass_rl.rearrange.MapDisagreementDetector`);
4. put each disagreement back (:class:`~mass_rl.rearrange.RearrangementPolicy`);
   then ``done``.

The agent reads observations only (``rgb``, ``depth``, ``intrinsics``,
``pose``, ``phase``, ``held``, ``action_success``); a ground-truth segmenter
or an oracle search policy, the privileged ablations, bring their own inputs.
It never holds the episode's ground truth: the evaluation scores what it
reports (:attr:`MassAgent.disagreements`) against the task
(:func:`mass_rl.evaluation.ground_truth.ground_truth_scores`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Generator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict
from tensordict.utils import NestedKey

from envs.classes import CLASS_INDEX, PICKUPABLE_TYPES
from envs.sim.actions import action_index
from mass_rl.mapping import SemanticVoxelMap
from mass_rl.navigation import LatticePlanner, LatticePose, PathFollower, Traversability
from mass_rl.perception import Segmenter
from mass_rl.rearrange import (
    Disagreement,
    FeatureMemory,
    MapDisagreementDetector,
    RearrangementPolicy,
)
from mass_rl.search import SearchPolicy
from mass_rl.transforms import SemanticMapTransform

__all__ = ["GoalRequest", "MapSource", "MassAgent"]

PICKUPABLE = [CLASS_INDEX[t] for t in PICKUPABLE_TYPES]
LOOK_AROUND = ("rotate_left",) * 3  # at each goal: the other three headings
FIXED = ("placed", "toggled")
MAP_INPUTS = ("depth", "intrinsics", "pose", "phase", "rgb")  # the map's observations

#: Phase -> that phase's map, for an agent whose maps someone else keeps (a map Transform).
MapSource = Callable[[int], SemanticVoxelMap]


@dataclass(frozen=True)
class GoalRequest:
    """The agent's plan asks for its next navigation goals (:meth:`MassAgent.decide`).

    Args:
        phase: the phase the goals are for (0 walkthrough, 1 unshuffle).
    """

    phase: int


class MassAgent:
    """Explore and map both phases, compare the maps, put things back.

    Args:
        segmenter: keyword-only; per-pixel classes (e.g.
            :class:`~mass_rl.perception.LearnedSegmenter`, or
            :class:`~mass_rl.perception.GroundTruthSegmenter` for the "GT
            Segmentation" ablation).
        search: keyword-only; chooses the exploration goals; its budget sets
            the goals per phase.
        detector: keyword-only; compares the maps (default
            :class:`~mass_rl.rearrange.MapDisagreementDetector`).
        explore_steps: keyword-only; steps each phase may spend exploring
            (walkthrough, unshuffle); the unshuffle's rest goes to rearranging.
        max_attempts: keyword-only; pickups tried per object.
        max_goal_steps: keyword-only; steps the agent may walk towards one
            navigation goal before it gives up on it and looks around where it
            stands; ``None``: no limit but the phase's ``explore_steps``.
        seed: keyword-only; the episode's seed (the search policy's choices).
        map_options: keyword-only; options of both phases' maps.
        maps: keyword-only; where the agent reads its maps when another
            component keeps them (e.g. ``functools.partial(transform.voxel_map, 0)``
            of a :class:`~mass_rl.transforms.SemanticMapTransform` that fuses
            every frame before the agent sees it); the agent then fuses
            nothing itself and needs no segmenter. ``None``: the agent keeps
            its maps with its own transform, fed by ``segmenter``.
        feature_memory: keyword-only; a :class:`~mass_rl.rearrange.FeatureMemory`
            fed every observation, for a ``detector`` that matches instances on
            image features (:class:`~mass_rl.rearrange.FeatureDistance` over the
            same memory: the paper's feature matching); ``None`` (default): the
            detector's own appearance cost, mean colour by default.

    Examples:
        >>> from envs import RearrangeSim, split_tasks
        >>> from mass_rl.perception import GroundTruthSegmenter
        >>> from mass_rl.search import make_search_policy
        >>> sim = RearrangeSim(width=32, height=32, privileged=True)
        >>> obs = sim.reset(split_tasks("val")[0].make())
        >>> agent = MassAgent(segmenter=GroundTruthSegmenter(),
        ...                   search=make_search_policy("frontier"))
        >>> agent.reset(obs)
        >>> 0 <= agent.act(obs) < len(sim.action_names)
        True
        >>> sim.close()
    """

    def __init__(
        self,
        *,
        segmenter: Segmenter | None,
        search: SearchPolicy,
        detector: MapDisagreementDetector | None = None,
        explore_steps: tuple[int, int] = (240, 250),
        max_attempts: int = 2,
        max_goal_steps: int | None = None,
        seed: int = 0,
        map_options: Mapping[str, Any] | None = None,
        maps: MapSource | None = None,
        feature_memory: FeatureMemory | None = None,
    ):
        if maps is None and not isinstance(segmenter, Segmenter):
            raise TypeError(
                f"segmenter must be a Segmenter (or give maps=), got {type(segmenter).__name__}"
            )
        if maps is not None and not callable(maps):
            raise TypeError(f"maps must map a phase to its SemanticVoxelMap, got {maps!r}")
        if not isinstance(search, SearchPolicy):
            raise TypeError(f"search must be a SearchPolicy, got {type(search).__name__}")
        if len(explore_steps) != 2 or min(explore_steps) < 0:
            raise ValueError(f"explore_steps must be two step counts >= 0, got {explore_steps!r}")
        self.segmenter = segmenter
        self.search = search
        self.detector = MapDisagreementDetector() if detector is None else detector
        self.explore_steps = tuple(int(s) for s in explore_steps)
        if max_goal_steps is not None and not (
            isinstance(max_goal_steps, int) and max_goal_steps > 0
        ):
            raise ValueError(
                f"max_goal_steps must be a step count >= 1 or None, got {max_goal_steps!r}"
            )
        self.max_goal_steps = max_goal_steps
        self.seed = int(seed)
        self.map_options = dict(map_options or {})
        self.feature_memory = feature_memory
        self._map_keeper = None
        if maps is None:
            self._map_keeper = SemanticMapTransform(
                confidence_key="confidence", map_options=self.map_options
            )
            maps = functools.partial(self._map_keeper.voxel_map, 0)
        self.map_source = maps
        self.traversability = Traversability()
        self.follower = PathFollower(LatticePlanner(self.traversability))
        self.rearranger = RearrangementPolicy(self.follower, max_attempts=max_attempts)

    # -- the agent protocol of mass_rl.evaluation.runner -----------------------------------------
    def reset(self, obs: Mapping) -> None:
        """Start an episode: fresh maps, traversability, search budget and plan."""
        del obs
        if self._map_keeper is not None:
            self._map_keeper.clear()
        if self.feature_memory is not None:
            self.feature_memory.clear()
        self.traversability.reset()
        self.follower.reset()
        self.search.reset(seed=self.seed)
        self.detection = None
        self.steps = [0, 0]
        self._phase = 0
        self._obs: Mapping | None = None
        self._plan = self._episode()
        self._started = False
        self._request: GoalRequest | None = None

    @property
    def phase(self) -> int:
        """The phase of the last observation (0 walkthrough, 1 unshuffle)."""
        return self._phase

    @property
    def maps(self) -> list[SemanticVoxelMap]:
        """The walkthrough's and the unshuffle's maps (the agent's own, or ``maps``')."""
        return [self.map_source(phase) for phase in (0, 1)]

    def act(self, obs: Mapping) -> int:
        """Observe ``obs`` (segment, map, traversability) and return the next action index."""
        self.observe(obs)
        return action_index(self.decide())

    def observe(self, obs: Mapping) -> None:
        """Take in an observation: fuse it into its phase's map, refresh the traversability.

        With ``maps``, the map is already fused; only the traversability is refreshed.
        """
        phase = int(np.asarray(obs["phase"]).reshape(()))
        if phase != self._phase:  # the walkthrough ended: plan on the unshuffle's own map
            self._phase = phase
            self.traversability.reset()
            self.follower.reset()
        if self._map_keeper is not None:
            self._update_map(obs)
        if self.feature_memory is not None:
            self.feature_memory.add(obs)
        self._update_traversability(phase)
        self._obs = obs

    def decide(self, *, pause_at_goals: bool = False) -> str | GoalRequest:
        """The next action's name for the last observation.

        Each time the plan needs navigation goals, ``search.next_goals`` is
        asked; with ``pause_at_goals`` the :class:`GoalRequest` is returned
        instead (while the phase has goals left in ``search.budget``), and
        the next call asks ``search`` and goes on. This is how a
        high-level env (:class:`~mass_rl.search.SemanticSearchEnv`) hands each
        goal to an outside policy: set the goal on the search policy, then
        call again.

        Returns:
            An action name of ``envs.ACTIONS``, or (``pause_at_goals``) a request.
        """
        if self._request is not None:
            step = self._plan.send(self._next_goals(self._request))
        else:
            step = self._plan.send(self._obs) if self._started else next(self._plan)
        self._started, self._request = True, None
        while isinstance(step, GoalRequest):
            if pause_at_goals and self.search.budget.remaining(step.phase):
                self._request = step
                return step
            step = self._plan.send(self._next_goals(step))
        self.steps[self._phase] += 1
        return step

    @property
    def disagreements(self) -> tuple[Disagreement, ...]:
        """What the map comparison found: empty until both explorations are over."""
        return () if self.detection is None else tuple(self.detection.disagreements)

    def episode_record(self) -> dict:
        """What the agent found and did: its disagreements and their outcomes.

        How well the disagreements match the true changes is the evaluation's
        to say (:func:`mass_rl.evaluation.ground_truth.ground_truth_scores`):
        the agent has no ground truth to score them with.

        Returns:
            ``disagreements`` (count), ``fixes`` (one dict per disagreement:
            kind, class, current, goal, status, attempts), and two of the
            paper's failure reasons (Appendix G) as 0/1: ``failure_rearrange``
            (a fix failed) and ``failure_out_of_time`` (the episode ended
            before every fix was tried).
        """
        found = self.disagreements
        outcomes = self.rearranger.outcomes
        return {
            "disagreements": len(found),
            "fixes": [outcome.to_dict() for outcome in outcomes],
            "failure_rearrange": int(any(o.status not in FIXED for o in outcomes)),
            "failure_out_of_time": int(self.detection is None or len(outcomes) < len(found)),
        }

    # -- per step --------------------------------------------------------------------------------
    def _update_map(self, obs: Mapping) -> None:
        inputs = [torch.as_tensor(_lookup(obs, key)) for key in self.segmenter.in_keys]
        seg = self.segmenter(*inputs)
        frame = {key: torch.as_tensor(obs[key]) for key in MAP_INPUTS}
        frame.update(class_index=seg.class_index, confidence=seg.confidence)
        self._map_keeper.fuse(TensorDict(frame, batch_size=()))

    def _update_traversability(self, phase: int) -> None:
        # Only the columns this frame touched can change: re-read those, not the whole map
        # (the traversability was reset with the phase's map, so both start empty).
        vmap = self.maps[phase]
        columns = vmap.touched_columns()
        if vmap.carve_free_space:  # carving may have emptied a column
            seen = vmap.seen_columns(columns=columns)
        else:  # each holds a voxel this frame observed, and only carving deletes voxels
            seen = torch.ones(len(columns), dtype=torch.bool)
        self.traversability.update_columns(
            columns, obstacles=vmap.obstacles(ignore_classes=PICKUPABLE, columns=columns), seen=seen
        )

    # -- the plan ----------------------------------------------------------------------------------
    def _episode(self) -> Generator[str | GoalRequest, Any, None]:
        yield from self._explore(0)
        if self._phase == 0:  # unless the walkthrough's step budget has ended it already
            yield "done"  # ends the walkthrough
        yield from self._explore(1)
        self.detection = self.detector(self.maps[0], self.maps[1])
        self.rearranger.observe(self._obs)
        yield from self.rearranger.run(
            self.detection.disagreements,
            instances=self.detection.unshuffle.instances,
            vmap=self.maps[1],
        )
        while True:
            yield "done"

    def _next_goals(self, request: GoalRequest) -> list:
        pose = LatticePose.from_pose(self._obs["pose"], self.traversability.lattice)
        return self.search.next_goals(
            vmap=self.maps[request.phase],
            traversability=self.traversability,
            pose=pose,
            phase=request.phase,
        )

    def _explore(self, phase: int) -> Generator[str | GoalRequest, Any, None]:
        cap = self.explore_steps[phase]

        def over() -> bool:  # the exploration's steps are spent, or the env ended the phase
            return self.steps[phase] >= cap or self._phase != phase

        while not over():
            goals = yield GoalRequest(phase)
            if not goals:
                return
            self.follower.set_goals(goals)
            # A phase the env ended has reset the follower (observe): ask it nothing more.
            while self._phase == phase and (action := self.follower.act(self._obs)) is not None:
                if self.steps[phase] >= cap:
                    self.follower.reset()  # its last move's outcome is not read: forget it
                    return
                if self.max_goal_steps is not None and self.follower.steps > self.max_goal_steps:
                    self.follower.reset()  # as above; look around here instead
                    break
                yield action
            for action in LOOK_AROUND:
                if over():
                    return
                yield action


def _lookup(obs: Mapping, key: NestedKey):
    """``obs[key]`` for a plain or nested (tuple) key of a dict of observations."""
    if isinstance(key, tuple):
        for part in key:
            obs = obs[part]
        return obs
    return obs[key]
