# The shipped learned segmenter (train.py algo=segmentation writes one).
name: learned
checkpoint: checkpoints/segmenter.pt
# Pixels whose class probability is below this add no class mass to the map (paper: 0.9).
detection_threshold: 0.9
# A lone voxel is the usual trace of a spurious detection.
min_instance_voxels: 2
