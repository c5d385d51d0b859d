# Uniformly random actions (envs.agents.RandomAgent); each episode's seed is
# `seed` plus a stable hash of the episode id.
name: random
seed: ${seed}
