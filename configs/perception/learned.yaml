# The shipped learned segmenter (train.py algo=segmentation writes one).
name: learned
checkpoint: checkpoints/segmenter.pt
# Pixels whose class probability is below this add no class mass to the map (paper: 0.9).
# Our segmenter is less confident than the paper's Mask R-CNN: on 40 val episodes with
# oracle search, 0.5 / 0.7 / 0.9 gave prop_fixed_strict 0.214 / 0.196 / 0.145 at
# disagreement precision 0.795 / 0.925 / 0.964 (docs/agent.md).
detection_threshold: 0.7
# A lone voxel is the usual trace of a spurious detection.
min_instance_voxels: 2
