# A smoke preset of algo=sb3_ppo for tests and a first look: a few seconds on 2 cores with
# budget.sim_steps=256 (and short phases, e.g. env.max_steps_walkthrough=10
# env.max_steps_unshuffle=15, so that episodes end).
name: sb3_ppo
# Seeds the policy, SB3's sampling and the envs' task orders (env i gets seed + i).
seed: ${seed}
# Image size the policy is trained on (evaluate with the same env.width/env.height).
width: 32
height: 32
# One env, in this process.
workers: 1
# subproc: one process per env (SubprocVecEnv); dummy: all in this process (DummyVecEnv).
vec_env: dummy
# Steps per env per rollout: 8 updates in 256 steps.
n_steps: 32
# Minibatch size of the PPO epochs (at most n_steps * workers).
batch_size: 32
# Passes over each rollout.
n_epochs: 2
# Adam learning rate.
lr: 3.0e-4
# Discount factor.
gamma: 0.99
# GAE lambda of the advantages.
gae_lambda: 0.95
# Entropy bonus.
ent_coef: 0.01
# PPO's clipping of the probability ratio.
clip_range: 0.2
# Weight of the value loss.
vf_coef: 0.5
# Gradient norm clipping.
max_grad_norm: 0.5
# Size of the image features of the CNN over rgb + depth (small: a smoke run).
cnn_dim: 64
# Write out/last.zip and out/last.json every this many rollouts (and at the end).
checkpoint_every: 2
# Torch threads for the policy.
threads: 1
# Where the policy runs: cpu | cuda | auto.
device: cpu
