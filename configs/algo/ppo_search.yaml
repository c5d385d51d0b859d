# PPO on the semantic-search action space (baselines/ppo_search.py, docs/baselines.md): the
# RL alternative to algo=bc, same observations, actions, mask and maps.
name: ppo_search
seed: ${seed}
# Maps from this segmenter at perception=learned's threshold, as algo=bc and agent=mass.
segmenter: checkpoints/segmenter.pt
detection_threshold: 0.7
goals_per_phase: 5
explore_steps: [240, 250]
width: 224
height: 224
# The actor is algo=bc's SemanticSearchPolicy (exported as search.pt for search=learned).
hidden: 64
dilations: [1, 2, 4, 8]
# Collector processes; goals (high-level steps) per worker per batch (about 11 an episode).
workers: 2
frames_per_worker: 32
# Not recurrent (the map is the memory): minibatches of single goals.
sequence_length: 1
epochs: 4
minibatches: 4
lr: 3.0e-4
anneal_lr: true
# Discount per simulator step (a goal of k steps is discounted by gamma ** k).
gamma: 0.995
lmbda: 0.95
clip_epsilon: 0.2
entropy_coeff: 0.01
critic_coeff: 0.5
max_grad_norm: 0.5
checkpoint_every: 2
validate_every: 0
val_episodes: 20
threads: 1
