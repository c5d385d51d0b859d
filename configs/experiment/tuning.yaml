# Where MaSS's tuned settings come from: each is chosen here, on train tasks set aside for
# tuning (split=tune: envs.tuning_tasks, which no imitation collection uses), never on the
# val or test episodes the other experiments report:
#   python evaluate.py experiment=tuning scale=small|medium|full
# (docs/experiments.md). One setting moves per row, the others stay at the shipped defaults
# (configs/perception/learned.yaml, configs/search/learned.yaml).
title: Tuning on train tasks
description: >-
  MaSS (learned segmenter, learned semantic search) on the tuning set of train tasks:
  the shipped defaults (detection threshold 0.7, instances of at least 2 voxels, goals
  sampled from the search policy's softmax at temperature 1) and one setting changed per
  row. A setting is changed from its default only where a row beats the defaults' row on
  prop_fixed_strict by more than the two rows' 68% CIs together.
splits: [tune]
metrics: [prop_fixed_strict, success, num_newly_misplaced, disagreement_precision, disagreement_recall]
overrides: [agent=mass, perception=learned, search=learned]
rows:
  - label: defaults
  - {label: detection threshold 0.6, overrides: [perception.detection_threshold=0.6]}
  - {label: detection threshold 0.8, overrides: [perception.detection_threshold=0.8]}
  - {label: min instance voxels 1, overrides: [perception.min_instance_voxels=1]}
  - {label: min instance voxels 4, overrides: [perception.min_instance_voxels=4]}
  - {label: search argmax, overrides: [search.argmax=true]}
  # experiment=feature_matching's gate (0.5 in cosine distance, the colour gate's value)
  # against none: the option's own setting, chosen here like the others.
  - {label: feature matching gate 0.5, overrides: [+agent.matching=features]}
  - label: feature matching no gate
    overrides: [+agent.matching=features, +agent.feature_max_cost=null]
