# The paper's Figure 3 (performance against perception quality), on this simulator:
#   python evaluate.py experiment=threshold scale=small|medium|full
# (docs/experiments.md). The paper gives the figure only, no numbers to set beside ours.
title: Detection threshold (paper Figure 3)
description: >-
  MaSS (learned segmenter, learned semantic search) with the map's detection threshold
  swept: pixels whose class probability is below it add no class mass to the map.
  perception=learned uses 0.7 (our segmenter is less confident than the paper's Mask
  R-CNN); the paper uses 0.9.
splits: [val, test]
metrics: [num_newly_misplaced, prop_fixed_strict, success]
sweep: detection threshold
overrides: [agent=mass, perception=learned, search=learned]
rows:
  - {value: 0.5, overrides: [perception.detection_threshold=0.5]}
  - {value: 0.6, overrides: [perception.detection_threshold=0.6]}
  - {value: 0.7, overrides: [perception.detection_threshold=0.7]}
  - {value: 0.8, overrides: [perception.detection_threshold=0.8]}
  - {value: 0.9, overrides: [perception.detection_threshold=0.9]}
  - {value: 0.95, overrides: [perception.detection_threshold=0.95]}
