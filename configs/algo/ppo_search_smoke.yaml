# A seconds-long preset of algo=ppo_search for tests (budget.sim_steps of a few hundred).
defaults:
  - ppo_search
  - _self_

goals_per_phase: 1
explore_steps: [20, 20]
width: 64
height: 64
hidden: 8
dilations: [1, 2]
workers: 1
frames_per_worker: 4
epochs: 1
minibatches: 1
checkpoint_every: 1
val_episodes: 1
