# The paper's Appendix G (its figure of why tasks fail), on this simulator:
#   python evaluate.py experiment=failures scale=small|medium|full
# (docs/experiments.md). Its rows are the MaSS rows of the leaderboard and the ablation,
# so it reuses their episodes (outputs/cache/). The paper gives the figure only.
title: Reasons for failure (paper Appendix G)
description: >-
  The share of episodes with each of the paper's four failure reasons (docs/agent.md),
  beside success: a flagged object not put back (failure_rearrange), something flagged
  that did not change (failure_wrongly_flagged), the episode's steps running out
  (failure_out_of_time), a changed object not flagged (failure_missed). An episode may
  have several.
splits: [val, test]
metrics: [success, failure_rearrange, failure_wrongly_flagged, failure_out_of_time, failure_missed]
overrides: [agent=mass]
rows:
  - label: MaSS
    overrides: [perception=learned, search=learned]
  - label: MaSS w/o semantic search
    overrides: [perception=learned, search=frontier]
  - label: + GT semantic search
    overrides: [perception=learned, search=oracle]
  - label: + GT segmentation
    overrides: [perception=gt, search=learned]
  - label: + GT both
    overrides: [perception=gt, search=oracle]
