# End-to-end PPO (baselines/ppo.py): a train.py algo=ppo checkpoint. It was trained at
# its own image size: set env.width/env.height to match (the error says which).
name: ppo
seed: ${seed}
checkpoint: outputs/train/ppo/policy.pt
# Take the most likely action instead of sampling from the policy.
deterministic: false
