"""The semantic search as a high-level torchrl action space: :class:`SemanticSearchEnv`.

A semi-MDP over the benchmark: one high-level step is one navigation goal.
The env holds the low-level torchrl env with the map Transform,
``TransformedEnv(RearrangeEnv, [SegmentationTransform,] SemanticMapTransform)``,
and a :class:`~mass_rl.agent.MassAgent` that reads its maps from that
Transform and takes its goals from the env's actions
(:class:`~mass_rl.search.external.ExternalSearchPolicy`). So the episode
the env plays for a sequence of cells is the one ``MassAgent`` plays when
its search policy picks the same cells, and the maps the policy sees are
the Transform's.

A step walks the agent to the chosen cell (the nearest reachable one if it
is not), looks around there, and runs on to the next point where a goal is
wanted. When a phase's goals are spent, the walkthrough ends and the
unshuffle begins; after the unshuffle's last goal the agent compares the
maps and rearranges to the end of the episode, all inside that last step,
and the RoomR metrics come out under ``("info", ...)``.

Reward (for RL on this env; privileged, training only): 1 for each object
the shuffle changed that the phase sees for the first time during the step,
plus ``prop_fixed_strict`` on the step that ends the episode.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import ActionMask, Compose, EnvBase, TransformedEnv

from envs.classes import CLASSES
from envs.metrics import METRIC_NAMES
from envs.sim.actions import action_index
from envs.torchrl_env import checked_action, episode_done_spec
from mass_rl.budget import SimStepBudget
from mass_rl.navigation import LatticePose
from mass_rl.perception import SegmentationTransform, Segmenter
from mass_rl.search.external import ExternalSearchPolicy
from mass_rl.search.observation import SEARCH_CELL_SIZE, SEARCH_PLANES, context_observation
from mass_rl.search.top_down import TopDownCells
from mass_rl.transforms import SemanticMapTransform, ground_truth_map_transform

__all__ = ["SemanticSearchEnv", "masked_search_env"]


class SemanticSearchEnv(EnvBase):
    """Each action is a top-down map cell to go to next; each step, one navigation goal.

    Observations: ``observation`` (the search policy's input,
    :func:`~mass_rl.search.search_observation`: the current phase's class
    map and the agent, seen, reachable, phase and goals-left planes),
    ``("map", "top_down")`` (the class map alone, the Transform's output),
    ``phase``, ``goals_left``, ``action_mask`` (bool over the flattened
    cells: the reachable ones) and ``low_level_steps`` (simulator steps the
    last step took). Actions: the flat cell index ``i * Y + j``. Wrap it in
    torchrl's ``ActionMask`` (:func:`masked_search_env`) so random actions
    and ``MaskedCategorical`` policies keep to reachable cells.

    Args:
        segmenter: keyword-only; the per-pixel classes the map is built from
            (a :class:`~mass_rl.perception.LearnedSegmenter`); ``None`` uses
            the simulator's ground truth (the env is then built privileged).
        goals_per_phase: keyword-only; navigation goals per phase (paper: 5).
        explore_steps: keyword-only; steps each phase may spend exploring.
        max_goal_steps: keyword-only; steps one goal may take (``None``: no limit).
        max_attempts: keyword-only; pickups tried per object when rearranging.
        map_options: keyword-only; options of the Transform's maps (``detection_threshold``, ...).
        detector: keyword-only; the map comparison (``MassAgent``'s default if ``None``).
        budget: keyword-only; a :class:`~mass_rl.budget.SimStepBudget` every
            simulator step is charged to, or ``None``.
        stop_at_budget: keyword-only; when ``budget`` is spent, end the episode
            (``truncated``) instead of raising ``BudgetExceededError``; every later
            step then ends at once without a simulator step, flagged
            ``("next", "budget_spent")`` (a PPO worker's share of the budget).
        seed: keyword-only; the agent's per-episode seed base (its rearrangement is deterministic).
        device: keyword-only; where the tensordicts live.
        **env_options: keyword-only; :class:`envs.RearrangeEnv`'s options
            (``split``, ``tasks``, ``width``, ``height``, ``max_steps``, ...).

    Raises:
        TypeError: for an unknown env option.
        ValueError: for invalid options.

    Examples:
        >>> env = masked_search_env(split="val", width=32, height=32, goals_per_phase=1)
        >>> td = env.rollout(5)
        >>> bool(td["next", "done"][-1]), int(td["next", "low_level_steps"].sum()) > 2
        (True, True)
        >>> env.close()
    """

    batch_locked = True

    def __init__(
        self,
        *,
        segmenter: Segmenter | None = None,
        goals_per_phase: int = 5,
        explore_steps: tuple[int, int] = (240, 250),
        max_goal_steps: int | None = None,
        max_attempts: int = 2,
        map_options: Mapping[str, Any] | None = None,
        detector=None,
        budget: SimStepBudget | None = None,
        stop_at_budget: bool = False,
        seed: int = 0,
        device: torch.device | str | None = None,
        **env_options,
    ):
        from envs import RearrangeEnv
        from mass_rl.agent import MassAgent

        super().__init__(device=device, batch_size=torch.Size())
        self.budget = budget
        self.stop_at_budget = bool(stop_at_budget)
        self._out_of_budget = False
        self.seed_base = int(seed)
        self._episodes = 0
        if segmenter is None:
            env_options = _with_ground_truth(env_options)
            self.map_transform = ground_truth_map_transform(
                cell_size=SEARCH_CELL_SIZE, map_options=map_options, write_observations=False
            )
            transforms = [self.map_transform]
        else:
            self.map_transform = SemanticMapTransform(
                confidence_key="class_confidence",
                cell_size=SEARCH_CELL_SIZE,
                map_options=map_options,
                write_observations=False,
            )
            transforms = [SegmentationTransform(segmenter), self.map_transform]
        self.low = TransformedEnv(RearrangeEnv(**env_options), Compose(*transforms))
        self.search = ExternalSearchPolicy(goals_per_phase=goals_per_phase)
        agent_options = {"detector": detector} if detector is not None else {}
        self.agent = MassAgent(
            segmenter=None,
            search=self.search,
            explore_steps=explore_steps,
            max_attempts=max_attempts,
            max_goal_steps=max_goal_steps,
            maps=functools.partial(self.map_transform.voxel_map, 0),
            **agent_options,
        )
        self.cells = TopDownCells()
        self._make_specs(goals_per_phase)

    # -- specs -----------------------------------------------------------------------------------
    def _make_specs(self, goals_per_phase: int) -> None:
        n_cells = self.cells.shape[0] * self.cells.shape[1]
        classes = (len(CLASSES), *self.cells.shape)
        self.observation_spec = Composite(
            observation=Bounded(0.0, 1.0, (classes[0] + len(SEARCH_PLANES), *classes[1:])),
            map=Composite(top_down=Bounded(0.0, 1.0, classes), shape=()),
            phase=Categorical(2, (1,), dtype=torch.int64),
            goals_left=Bounded(0, goals_per_phase, (1,), dtype=torch.int64),
            action_mask=Categorical(2, (n_cells,), dtype=torch.bool),
            low_level_steps=Bounded(0, 2**31 - 1, (1,), dtype=torch.int64),
            budget_spent=Categorical(2, (1,), dtype=torch.bool),
            info=Composite({name: Unbounded((1,)) for name in METRIC_NAMES}, shape=()),
            shape=(),
        )
        self.action_spec = Categorical(n_cells, shape=(), dtype=torch.int64)
        self.reward_spec = Unbounded((1,))
        self.full_done_spec = episode_done_spec()

    # -- torchrl hooks ---------------------------------------------------------------------------
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        self._low = self.low.reset(**kwargs)
        self.agent.seed = self.seed_base + self._episodes
        self._episodes += 1
        self.agent.reset(self._low)
        self.agent.observe(self._low)
        self._seen = self._oracle_changed_seen()
        steps, done = self._run_to_goal_request()
        if done and not self._out_of_budget:
            raise RuntimeError("the episode ended before its first goal; is goals_per_phase 0?")
        out = self._observation(steps)
        out.update(self.full_done_spec.zero())
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        spent_before = self._out_of_budget
        self.search.set_goal(self._cell_of(tensordict.get("action")))
        steps, done = (0, True) if spent_before else self._run_to_goal_request()
        seen = self._oracle_changed_seen()
        reward = float(sum(seen) - sum(self._seen))
        self._seen = seen
        info = self._low["info"]
        if done:
            reward += float(info["prop_fixed_strict"])
        out = self._observation(steps, budget_spent=spent_before)
        out.set("reward", torch.tensor([reward], dtype=torch.float32))
        truncated = bool(self._low["truncated"]) or self._out_of_budget
        out.set("done", torch.tensor([done]))
        out.set("terminated", torch.tensor([done and not truncated]))
        out.set("truncated", torch.tensor([done and truncated]))
        return out

    def _set_seed(self, seed: int | None) -> None:
        self.low.set_seed(0 if seed is None else seed)
        self.seed_base = 0 if seed is None else int(seed)
        self._episodes = 0

    def close(self, *, raise_if_closed: bool = True) -> None:
        """Close the low-level env (its simulator)."""
        if "low" in self.__dict__:
            self.low.close(raise_if_closed=False)
        super().close(raise_if_closed=raise_if_closed)

    # -- internals -------------------------------------------------------------------------------
    def _run_to_goal_request(self) -> tuple[int, bool]:
        """Step the low-level env with the agent's actions until it wants a goal the env sets.

        Returns:
            The simulator steps taken and whether the episode ended.
        """
        from mass_rl.agent import GoalRequest

        steps = 0
        while True:
            decision = self.agent.decide(pause_at_goals=True)
            if isinstance(decision, GoalRequest):
                if self._reachable().any():
                    return steps, False
                continue  # nowhere to go: the agent ends the phase's exploration itself
            if self.budget is not None:
                if self.stop_at_budget and self.budget.remaining == 0:
                    self._out_of_budget = True
                    return steps, True
                self.budget.spend(1)
            step = self._low.empty()
            step.set("action", torch.tensor(action_index(decision)))
            self._low = self.low.step(step)["next"]
            steps += 1
            if bool(self._low["done"]):
                return steps, True
            self.agent.observe(self._low)

    def _context(self):
        agent = self.agent
        pose = LatticePose.from_pose(self._low["pose"], agent.traversability.lattice)
        phase = agent.phase
        return self.search.context(agent.maps[phase], agent.traversability, pose, phase)

    def _reachable(self) -> torch.Tensor:
        return torch.from_numpy(self._context().reachable.copy())

    def _observation(self, steps: int, *, budget_spent: bool = False) -> TensorDict:
        context = self._context()
        # Read once per high-level step: the transform brings the map up to date only now.
        top_down = self.map_transform.top_down()
        observation = context_observation(context, budget=self.search.budget, top_down=top_down)
        reachable = torch.from_numpy(context.reachable.copy()).flatten()
        return TensorDict(
            {
                "observation": observation,
                "map": {"top_down": top_down.clone()},
                "phase": torch.tensor([context.phase]),
                "goals_left": torch.tensor([self.search.budget.remaining(context.phase)]),
                "action_mask": reachable,
                "low_level_steps": torch.tensor([steps]),
                "budget_spent": torch.tensor([budget_spent]),
                "info": self._low["info"].clone(),
            },
            batch_size=(),
            device=self.device,
        )

    def _cell_of(self, action: torch.Tensor | None) -> tuple[int, int]:
        n = self.action_spec.space.n
        index = checked_action(action, n, valid="a flat top-down cell index i * Y + j")
        return divmod(index, self.cells.shape[1])

    def _oracle_changed_seen(self) -> tuple[int, int]:
        """Ground truth for the reward only: changed objects each phase has seen."""
        return self.low.base_env.sim.changed_seen()


def _with_ground_truth(env_options: dict[str, Any]) -> dict[str, Any]:
    """The low-level env's options with ground truth on (the map's GT segmentation reads it)."""
    return {**env_options, "privileged": True}


def masked_search_env(**options) -> TransformedEnv:
    """A :class:`SemanticSearchEnv` behind torchrl's ``ActionMask``: only reachable cells.

    Args:
        **options: keyword-only; :class:`SemanticSearchEnv`'s options.

    Returns:
        ``TransformedEnv(SemanticSearchEnv(**options), ActionMask())``.
    """
    return TransformedEnv(SemanticSearchEnv(**options), ActionMask())
