"""The PPO loop's correctness check: it must solve gymnasium ``CartPole-v1``.

``benchmarks/ppo_sanity.py`` runs :func:`train_cartpole` to a budget and scores the
greedy policy over 20 episodes (solved: mean return >= 475); a test runs it briefly.
The loop is :func:`baselines.ppo_core.train_ppo_loop`, the very code ``algo=ppo`` runs,
with the same recurrent core (:func:`baselines.networks.actor_critic`) over an MLP encoder.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import torch
from tensordict.nn import TensorDictModule
from torchrl.envs import (
    Compose,
    ExplorationType,
    GymEnv,
    InitTracker,
    RewardScaling,
    RewardSum,
    StepCounter,
    TransformedEnv,
    set_exploration_type,
)

from baselines.networks import VectorEncoder, actor_critic, recurrent_primer
from baselines.ppo_core import PPOModules, PPOSettings, train_ppo_loop
from mass_rl.budget import SimStepBudget

__all__ = ["CARTPOLE_SETTINGS", "cartpole_modules", "evaluate_cartpole", "train_cartpole"]

HIDDEN = 64
#: The recipe of ``torchrl_rl_recipes.md`` section 1, on 2 workers of 1 env.
CARTPOLE_SETTINGS = {
    "workers": 2,
    "frames_per_worker": 512,
    "epochs": 4,
    "minibatches": 4,
    "sequence_length": 32,
    "lr": 1e-3,
    "entropy_coeff": 0.01,
    "checkpoint_every": 10,
}


def make_cartpole_env(*, reward_scale: float = 0.1) -> TransformedEnv:
    """CartPole-v1 with index actions, the GRU's primer and scaled rewards (raw sums kept)."""
    return TransformedEnv(
        GymEnv("CartPole-v1", categorical_action_encoding=True),
        Compose(
            StepCounter(),
            InitTracker(),
            RewardSum(),
            RewardScaling(loc=0.0, scale=reward_scale),
            recurrent_primer(HIDDEN),
        ),
    )


def cartpole_modules() -> PPOModules:
    """The recurrent actor-critic for CartPole's 4 observations and 2 actions."""
    encoder = TensorDictModule(
        VectorEncoder(4, HIDDEN), in_keys=["observation"], out_keys=["embed"]
    )
    return actor_critic(encoder, embed=HIDDEN, num_actions=2, hidden=HIDDEN)


def train_cartpole(
    out: Path, *, frames: int, seed: int = 0, progress: bool = False, **options
) -> dict[str, Any]:
    """Train :func:`cartpole_modules` for ``frames`` env steps with :func:`train_ppo_loop`.

    Args:
        out: the run directory (resumable).
        frames: keyword-only; the budget of env steps.
        seed: keyword-only; the run's seed.
        progress: keyword-only; show a progress bar.
        **options: keyword-only; :class:`PPOSettings` overrides of :data:`CARTPOLE_SETTINGS`.

    Returns:
        The loop's metrics plus ``eval_mean_return`` over 20 greedy episodes.
    """
    settings = PPOSettings.from_options({**CARTPOLE_SETTINGS, "seed": seed, **options})
    torch.manual_seed(settings.seed)  # the initial weights
    modules = cartpole_modules()
    metrics = train_ppo_loop(
        make_env=functools.partial(make_cartpole_env),
        modules=modules,
        settings=settings,
        out=out,
        budget=SimStepBudget(frames),
        progress=progress,
    )
    return {**metrics, "eval_mean_return": evaluate_cartpole(modules, episodes=20, seed=seed)}


def evaluate_cartpole(modules: PPOModules, *, episodes: int = 20, seed: int = 0) -> float:
    """Mean return of the greedy (mode) policy over ``episodes`` CartPole episodes."""
    env = make_cartpole_env()
    env.set_seed(seed + 1_000_003)  # episodes the training never reset to
    returns = []
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(episodes):
            rollout = env.rollout(500, modules.actor, break_when_any_done=True)
            returns.append(float(rollout["next", "episode_reward"][-1]))
    env.close()
    return sum(returns) / len(returns)
