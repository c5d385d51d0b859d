"""The baselines MaSS is measured against, one module per algorithm (docs/baselines.md).

- :mod:`baselines.ppo`: ``algo=ppo``, end-to-end recurrent PPO on the 59 RoomR actions;
- :mod:`baselines.ppo_search`: ``algo=ppo_search``, PPO on the semantic-search actions;
- :mod:`baselines.sb3_ppo`: ``algo=sb3_ppo``, stable-baselines3 PPO on the gymnasium env;
- :mod:`baselines.ppo_core`: the one torchrl PPO loop the first two (and the CartPole
  check in :mod:`baselines.cartpole`) run.
"""

from baselines.ppo import PPOAgent, train_ppo
from baselines.ppo_core import PPOModules, PPOSettings, read_policy_checkpoint, train_ppo_loop
from baselines.ppo_search import train_ppo_search

__all__ = [
    "PPOAgent",
    "PPOModules",
    "PPOSettings",
    "read_policy_checkpoint",
    "train_ppo",
    "train_ppo_loop",
    "train_ppo_search",
]
