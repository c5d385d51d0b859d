"""``algo=ppo_search``: PPO on the semantic-search action space, the RL alternative to imitation.

Same observations, actions and action mask as ``algo=bc``
(:class:`~mass_rl.search.env.SemanticSearchEnv` behind torchrl's ``ActionMask``, maps
from the shipped segmenter at 224x224): one action is a navigation goal, a cell of the
phase's top-down map. The actor is :class:`~mass_rl.search.SemanticSearchPolicy`, the
network BC trains, so a trained policy plays in ``MassAgent`` as ``search=learned``
(``search.pt``, exported at every checkpoint); the critic is a small strided CNN over
the same planes. GAE discounts each goal by ``gamma ** low_level_steps``; each worker
spends its own share of the budget (``semi_mdp=True`` of
:func:`~baselines.ppo_core.train_ppo_loop`). The reward is the env's: changed objects
seen for the first time in a phase, plus the final ``prop_fixed_strict`` (privileged,
a training signal only).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.envs import ActionMask, Compose, InitTracker, RewardSum, TransformedEnv
from torchrl.modules import MaskedCategorical, ProbabilisticActor

from baselines.networks import TopDownMapEncoder
from baselines.ppo_core import PPOModules, PPOSettings, train_ppo_loop
from mass_rl.budget import SimStepBudget
from mass_rl.search.network import SemanticSearchPolicy, save_search_checkpoint

__all__ = [
    "SEARCH_OPTIONS",
    "check_options",
    "make_search_env",
    "search_modules",
    "train_ppo_search",
]

#: ``algo`` options of the env and networks, beside :class:`PPOSettings`'s.
SEARCH_OPTIONS = {
    "name": "ppo_search",
    "segmenter": "checkpoints/segmenter.pt",
    "detection_threshold": 0.7,
    "goals_per_phase": 5,
    "explore_steps": [240, 250],
    "width": 224,
    "height": 224,
    "hidden": 64,
    "dilations": [1, 2, 4, 8],
    "val_episodes": 20,
}


class _FlatLogits(nn.Module):
    """The search network's per-cell logits, flattened to the env's action index ``i * Y + j``."""

    def __init__(self, net: SemanticSearchPolicy):
        super().__init__()
        self.net = net

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return self.net(observation).flatten(-2)


class _Value(nn.Module):
    def __init__(self, channels: int):
        super().__init__()
        self.encoder = TopDownMapEncoder(channels)
        self.head = nn.Linear(self.encoder.out_features, 1)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return self.head(self.encoder(observation))


def search_modules(*, hidden: int, dilations: tuple[int, ...]) -> PPOModules:
    """The masked actor (a :class:`SemanticSearchPolicy`) and its CNN critic.

    Args:
        hidden: keyword-only; the search network's width.
        dilations: keyword-only; its dilations.

    Returns:
        The modules; ``modules.actor.module[0].module.net`` is the search network.

    Examples:
        >>> modules = search_modules(hidden=8, dilations=(1, 2))
        >>> modules.recurrent
        False
    """
    net = SemanticSearchPolicy(hidden=hidden, dilations=tuple(dilations))
    logits = TensorDictModule(_FlatLogits(net), in_keys=["observation"], out_keys=["logits"])
    actor = ProbabilisticActor(
        logits,
        in_keys={"logits": "logits", "mask": "action_mask"},
        distribution_class=MaskedCategorical,
        return_log_prob=True,
    )
    critic = TensorDictModule(
        _Value(net.in_channels), in_keys=["observation"], out_keys=["state_value"]
    )
    return PPOModules(actor=actor, critic=critic, recurrent=False)


def search_network(modules: PPOModules) -> SemanticSearchPolicy:
    """The actor's :class:`SemanticSearchPolicy` (what ``search=learned`` plays)."""
    return modules.actor.module[0].module.net


def make_search_env(
    *,
    budget: SimStepBudget | None = None,
    tasks: tuple,
    segmenter: str,
    detection_threshold: float,
    goals_per_phase: int,
    explore_steps: tuple[int, int],
    width: int,
    height: int,
    max_steps: tuple[int, int],
) -> TransformedEnv:
    """One worker's env: the masked semantic-search env on ``tasks``, stopping at its budget share.

    Args:
        budget: keyword-only; the worker's share (``stop_at_budget``), or ``None``.
        tasks: keyword-only; the task keys resets draw from.
        segmenter: keyword-only; the segmenter checkpoint the maps are built from.
        detection_threshold: keyword-only; the maps' detection threshold.
        goals_per_phase: keyword-only; navigation goals per phase.
        explore_steps: keyword-only; exploration steps per phase.
        width: keyword-only; image width.
        height: keyword-only; image height.
        max_steps: keyword-only; the phases' step budgets.

    Returns:
        ``SemanticSearchEnv`` + ``ActionMask``, ``InitTracker`` and ``RewardSum``.
    """
    from mass_rl.perception import LearnedSegmenter
    from mass_rl.search.env import SemanticSearchEnv

    env = SemanticSearchEnv(
        segmenter=LearnedSegmenter(checkpoint=segmenter),
        goals_per_phase=goals_per_phase,
        explore_steps=tuple(explore_steps),
        map_options={"detection_threshold": detection_threshold},
        budget=budget,
        stop_at_budget=budget is not None,
        tasks=tasks,
        width=width,
        height=height,
        max_steps=max_steps,
    )
    return TransformedEnv(env, Compose(ActionMask(), InitTracker(), RewardSum()))


def check_options(
    algo_cfg: Mapping[str, Any], env_cfg: Mapping[str, Any]
) -> tuple[dict[str, Any], PPOSettings]:
    """Every ``algo=ppo_search`` option checked before any work starts.

    Args:
        algo_cfg: the ``algo`` config.
        env_cfg: the ``env`` config (``env.map`` does not apply: the search env is all map).

    Returns:
        The env and network options, and the loop's settings.

    Raises:
        ValueError: naming the bad option and what is valid.
    """
    options = {**SEARCH_OPTIONS, **{k: algo_cfg[k] for k in SEARCH_OPTIONS if k in algo_cfg}}
    settings = PPOSettings.from_options(algo_cfg, ignore=tuple(SEARCH_OPTIONS))
    if not Path(options["segmenter"]).is_file():
        raise ValueError(f"algo.segmenter: no segmenter checkpoint at {options['segmenter']}")
    if int(options["goals_per_phase"]) < 1:
        raise ValueError(f"algo.goals_per_phase must be >= 1, got {options['goals_per_phase']}")
    if env_cfg.get("map"):
        raise ValueError("env.map=true does not apply to algo=ppo_search (it acts on the map)")
    return options, settings


def train_ppo_search(
    algo_cfg: Mapping[str, Any],
    out: Path,
    *,
    budget: SimStepBudget,
    env_cfg: Mapping[str, Any],
    validate: Callable[[Path, int], Mapping[str, float]] | None = None,
    logger=None,
    progress: bool = True,
) -> dict[str, Any]:
    """``python train.py algo=ppo_search``: PPO over navigation goals until the budget is spent.

    Args:
        algo_cfg: the ``algo`` config (:data:`SEARCH_OPTIONS` and :class:`PPOSettings`).
        out: the run directory; ``search.pt`` is the policy for ``search=learned``.
        budget: keyword-only; the simulator steps to spend.
        env_cfg: keyword-only; the ``env`` config (phases and train task subset).
        validate: keyword-only; scores ``search.pt`` on val (called with ``policy.pt``'s path).
        logger: keyword-only; a ``torchrl.record`` logger or ``None``.
        progress: keyword-only; show a progress bar.

    Returns:
        The metrics (``out/metrics.json``).

    Raises:
        ValueError: for an unknown or invalid option.
    """
    from envs import select_tasks

    options, settings = check_options(algo_cfg, env_cfg)
    tasks = select_tasks(
        "train",
        room_types=env_cfg.get("room_types"),
        episode_indices=env_cfg.get("episode_indices"),
    )
    make_env = functools.partial(
        make_search_env,
        tasks=tasks,
        segmenter=str(options["segmenter"]),
        detection_threshold=float(options["detection_threshold"]),
        goals_per_phase=int(options["goals_per_phase"]),
        explore_steps=tuple(options["explore_steps"]),
        width=int(options["width"]),
        height=int(options["height"]),
        max_steps=(int(env_cfg["max_steps_walkthrough"]), int(env_cfg["max_steps_unshuffle"])),
    )
    torch.manual_seed(settings.seed)  # the initial weights
    modules = search_modules(hidden=int(options["hidden"]), dilations=tuple(options["dilations"]))

    def export(run_dir: Path, trained: PPOModules) -> None:
        tmp = run_dir / ".search.pt.tmp"
        save_search_checkpoint(tmp, search_network(trained), sim_steps=budget.used)
        tmp.replace(run_dir / "search.pt")

    return train_ppo_loop(
        make_env=make_env,
        modules=modules,
        settings=settings,
        out=out,
        budget=budget,
        semi_mdp=True,
        extra_checkpoint={"algo": "ppo_search"},
        validate=validate,
        on_save=export,
        logger=logger,
        progress=progress,
    )
