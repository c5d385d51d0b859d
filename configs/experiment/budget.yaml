# The paper's Figure 4 (performance against the exploration budget), on this simulator:
#   python evaluate.py experiment=budget scale=small|medium|full
# (docs/experiments.md). The paper gives the figure only, no numbers to set beside ours.
title: Exploration budget (paper Figure 4)
description: >-
  MaSS (learned segmenter, learned semantic search) with the number of navigation goals
  per phase swept (the paper: 5). Exploration stops at agent.explore_steps (240 and 250
  steps) whatever the goals left.
splits: [val, test]
metrics: [num_newly_misplaced, prop_fixed_strict, success]
sweep: navigation goals per phase
overrides: [agent=mass, perception=learned, search=learned]
rows:
  - {value: 1, overrides: [search.goals_per_phase=1]}
  - {value: 3, overrides: [search.goals_per_phase=3]}
  - {value: 5, overrides: [search.goals_per_phase=5]}
  - {value: 10, overrides: [search.goals_per_phase=10]}
  - {value: 15, overrides: [search.goals_per_phase=15]}
