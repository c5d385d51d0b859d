# The paper's Appendix H (instances matched on image features instead of mean colour), on
# this simulator:
#   python evaluate.py experiment=feature_matching scale=small|medium|full
# (docs/experiments.md). +agent.matching=features is added on the command line because
# configs/agent/mass.yaml leaves the option out: its default (color) then keys the cache
# as before, so the colour rows are the ablation's own evaluations.
title: Feature matching (paper Appendix H)
description: >-
  MaSS (learned segmenter, learned semantic search) with instances matched across the
  two maps on their mean voxel colour (the default) and on their mean image feature
  (+agent.matching=features: the shipped segmenter's encoder activations at 1/8
  resolution, 64 channels, averaged per voxel over the frames that saw it, then per
  instance; the paper's ImageNet ResNet-50 cannot be downloaded here), with the learned
  segmenter and with ground-truth segmentation. The gate on the feature distance (0.5
  in cosine distance) was set before any run, not tuned. The paper's columns are its
  Appendix H table on RoomR in AI2-THOR, its percentages / 100.
splits: [val, test]
metrics: [prop_fixed_strict, success, disagreement_precision, disagreement_recall]
overrides: [agent=mass, search=learned]
rows:
  - label: MaSS
    overrides: [perception=learned]
  - label: MaSS + feature matching
    overrides: [perception=learned, +agent.matching=features]
  - label: GT segmentation
    overrides: [perception=gt]
  - label: GT segmentation + feature matching
    overrides: [perception=gt, +agent.matching=features]
paper:
  MaSS:
    val: {prop_fixed_strict: 0.1747, success: 0.0630}
    test: {prop_fixed_strict: 0.1662, success: 0.0463}
  MaSS + feature matching:
    val: {prop_fixed_strict: 0.2306, success: 0.0781}
    test: {prop_fixed_strict: 0.2359, success: 0.0679}
