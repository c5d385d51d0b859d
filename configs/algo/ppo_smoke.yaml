# A seconds-long preset of algo=ppo for tests and a first look (budget.sim_steps=256).
defaults:
  - ppo
  - _self_

width: 64
height: 64
hidden: 16
workers: 1
frames_per_worker: 64
epochs: 1
minibatches: 1
sequence_length: 16
checkpoint_every: 1
val_episodes: 1
