# MaSS (mass_rl.agent.MassAgent): maps both phases, compares them, puts things back.
# Its segmenter and search policy come from the perception and search groups.
name: mass
seed: ${seed}
perception: ${perception}
search: ${search}
# Steps each phase may spend exploring (walkthrough, unshuffle); the rest of the
# unshuffle's 500 goes to rearranging.
explore_steps: [240, 250]
# Both maps fuse every pixel_stride-th pixel of each image row and column (1: all).
# 2 halved the map update's time (before its compiled kernels) but costs success
# (docs/agent.md: 0.74 -> 0.64 with GT segmentation and oracle search, 100 val episodes).
pixel_stride: 1
# Pickups (and drops) tried per object, each from another viewpoint.
max_attempts: 2
# Map comparison: a voxel counts for a class above this probability (the smallest
# 3D component that is an instance depends on the segmenter: perception.min_instance_voxels).
instance_threshold: 0.25
