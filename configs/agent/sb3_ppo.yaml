# stable-baselines3 PPO (baselines/sb3_ppo.py): a train.py algo=sb3_ppo run's last.zip (or
# its directory). It was trained at its own image size: set env.width/env.height to match.
name: sb3_ppo
seed: ${seed}
checkpoint: outputs/train/sb3_ppo/last.zip
# Take the most likely action instead of sampling from the policy.
deterministic: false
