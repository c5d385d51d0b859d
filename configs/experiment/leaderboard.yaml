# The paper's Table 1 (the 2-phase rearrangement leaderboard), on this simulator:
#   python evaluate.py experiment=leaderboard scale=small|medium|full
# (docs/experiments.md). The PPO rows need checkpoints the repository does not ship
# (python benchmarks/budget_comparison.py trains them): each is skipped while missing.
title: Leaderboard (paper Table 1)
description: >-
  MaSS with the shipped learned segmenter and learned semantic search; the same with
  frontier exploration in place of semantic search (the paper's "Ours w/o Semantic
  Search"); uniformly random actions; and the PPO baselines of the equal-budget
  comparison where their checkpoints exist (PPO + map is the paper's "VRR + Map"
  row). The paper's columns are its Table 1 on RoomR in AI2-THOR, its percentages / 100.
splits: [val, test]
metrics: [prop_fixed_strict, success, energy_prop]
rows:
  - label: MaSS
    overrides: [agent=mass, perception=learned, search=learned]
  - label: MaSS w/o semantic search
    overrides: [agent=mass, perception=learned, search=frontier]
  - label: random
    overrides: [agent=random]
  # A PPO row runs once its training has finished: metrics.json is written last (a
  # checkpoint exists from the first save on, half-trained).
  - label: PPO
    overrides: [agent=ppo, agent.checkpoint=outputs/comparison/x1/ppo/policy.pt, env.width=64, env.height=64]
    requires: outputs/comparison/x1/ppo/metrics.json
  # The agent keeps the map as in training: its checkpoint says how.
  - label: PPO + map
    overrides: [agent=ppo, agent.checkpoint=outputs/comparison/x1/ppo_map/policy.pt, env.width=64, env.height=64]
    requires: outputs/comparison/x1/ppo_map/metrics.json
  - label: PPO over search actions
    overrides: [agent=mass, perception=learned, search=learned, search.checkpoint=outputs/comparison/x1/ppo_search/search.pt]
    requires: outputs/comparison/x1/ppo_search/metrics.json
# Table 1. Its test row of "Ours" (16.56 / 4.70) differs from the paper's Table 4 and
# text (16.62 +- 0.89 / 4.63 +- 0.67); Table 1 is given.
paper:
  MaSS:
    val: {prop_fixed_strict: 0.1747, success: 0.0630}
    test: {prop_fixed_strict: 0.1656, success: 0.0470}
  MaSS w/o semantic search:
    val: {prop_fixed_strict: 0.1577, success: 0.0430}
    test: {prop_fixed_strict: 0.1511, success: 0.0360}
  PPO + map:
    val: {prop_fixed_strict: 0.0118, success: 0.0040}
    test: {prop_fixed_strict: 0.0053, success: 0.0000}
