# The paper's Table 2 (component ablation), on this simulator:
#   python evaluate.py experiment=ablation scale=small|medium|full
# (docs/experiments.md). "GT" rows read privileged ground truth (evaluate.py builds their
# simulator with privileged=True): ablations, not methods.
title: Component ablation (paper Table 2)
description: >-
  MaSS (learned segmenter, learned semantic search), then with ground-truth semantic
  search (search=oracle: the places of the changed objects), ground-truth segmentation
  (perception=gt), and both. The paper's columns are its Table 2 on RoomR in AI2-THOR
  (the MaSS row: its Table 1), its percentages / 100.
splits: [val, test]
metrics: [prop_fixed_strict, success, disagreement_precision, disagreement_recall]
overrides: [agent=mass]
rows:
  - label: MaSS
    overrides: [perception=learned, search=learned]
  - label: + GT semantic search
    overrides: [perception=learned, search=oracle]
  - label: + GT segmentation
    overrides: [perception=gt, search=learned]
  - label: + GT both
    overrides: [perception=gt, search=oracle]
paper:
  MaSS:
    val: {prop_fixed_strict: 0.1747, success: 0.0630}
    test: {prop_fixed_strict: 0.1656, success: 0.0470}
  + GT semantic search:
    val: {prop_fixed_strict: 0.2124, success: 0.0760}
    test: {prop_fixed_strict: 0.1979, success: 0.0610}
  + GT segmentation:
    val: {prop_fixed_strict: 0.6666, success: 0.4560}
    test: {prop_fixed_strict: 0.5929, success: 0.3755}
  + GT both:
    val: {prop_fixed_strict: 0.6846, success: 0.4860}
    test: {prop_fixed_strict: 0.5950, success: 0.3833}
