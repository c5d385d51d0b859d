# Ground-truth segmentation (the "GT Segmentation" ablation; privileged).
name: gt
# Pixels whose class probability is below this add no class mass to the map (paper: 0.9).
detection_threshold: 0.9
# Ground truth has no spurious pixels: one voxel is an instance (flat objects on the floor
# often fill only one). Val, 100 episodes with search=oracle: success 0.28 with 2, 0.35 with 1.
min_instance_voxels: 1
