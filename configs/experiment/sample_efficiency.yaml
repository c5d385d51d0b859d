# The equal-budget comparison (docs/baselines.md) as an experiment:
#   python evaluate.py experiment=sample_efficiency scale=small|medium|full
# (docs/experiments.md). It has no rows: it reuses the training runs and val evaluations
# of `python benchmarks/budget_comparison.py` (outputs/comparison/), trains and evaluates
# nothing, and names the command that makes whatever is missing.
title: Sample efficiency (MaSS against PPO, the same simulator steps)
description: >-
  Each side's val prop_fixed_strict against the simulator steps its training spent: the
  MaSS side (the learned segmenter's training images plus behaviour cloning's
  collection) and the PPO baselines trained with that budget (end-to-end PPO, PPO with
  the map, PPO over the search actions), with random actions for scale.
splits: [val]
metrics: [prop_fixed_strict, success, energy_prop]
analysis: sample_efficiency
options:
  runs: outputs/comparison
  multiple: 1
  methods: [ppo, ppo_map, ppo_search]
  # The comparison's MaSS row (README, docs/baselines.md: --mass-eval).
  mass_eval: outputs/eval/val100_learned_learned
  # The MaSS side before behaviour cloning: the learned segmenter alone (its training
  # images), with frontier search, which learns nothing (README's search table).
  segmenter_eval: outputs/eval/val100_learned_frontier
  # BC's learning curve: behaviour cloning on the first maps of the shipped run's dataset
  # (python train.py algo=bc algo.maps=MAPS algo.val_episodes=0 output_dir=DIR, DIR/dataset
  # linked to outputs/train/bc/dataset), each evaluated into DIR/eval_val.
  bc_prefixes:
    1500: outputs/train/bc_m1500
    3000: outputs/train/bc_m3000
