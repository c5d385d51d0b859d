# Stable-baselines3 PPO (MultiInputPolicy) on the gymnasium env RoomRearrange-v0, for users
# of SB3 (baselines/sb3_ppo.py). Trains on the env group's train tasks (env.room_types,
# env.episode_indices, phase budgets, fov) at this file's image size; every env step is one
# simulator step of budget.sim_steps. Rerunning with the same output_dir resumes.
name: sb3_ppo
# Seeds the policy, SB3's sampling and the envs' task orders (env i gets seed + i).
seed: ${seed}
# Image size the policy is trained on (evaluate with the same env.width/env.height).
width: 64
height: 64
# Envs stepped together; with vec_env=subproc each runs in its own process (2 for the
# 2-core machine). The last checkpoint leaves fewer than `workers` budget steps unspent.
workers: 2
# subproc: one process per env (SubprocVecEnv); dummy: all in this process (DummyVecEnv).
vec_env: subproc
# Steps per env per rollout (one PPO update per rollout of n_steps * workers steps).
n_steps: 256
# Minibatch size of the PPO epochs (at most n_steps * workers; a divisor avoids a short batch).
batch_size: 64
# Passes over each rollout.
n_epochs: 4
# Adam learning rate.
lr: 3.0e-4
# Discount factor.
gamma: 0.99
# GAE lambda of the advantages.
gae_lambda: 0.95
# Entropy bonus: keeps the 59-way action distribution from collapsing early.
ent_coef: 0.01
# PPO's clipping of the probability ratio.
clip_range: 0.2
# Weight of the value loss.
vf_coef: 0.5
# Gradient norm clipping.
max_grad_norm: 0.5
# Size of the image features of the CNN over rgb + depth (RoomFeatures).
cnn_dim: 256
# Write out/last.zip and out/last.json every this many rollouts (and at the end).
checkpoint_every: 10
# Torch threads for the policy (the env workers use none).
threads: 2
# Where the policy runs: cpu | cuda | auto (the simulator always runs on the CPU).
device: cpu
