# Benchmark defaults (RoomR-style): 224x224 RGB-D, 90 degree FOV, and the
# per-phase step budgets.
width: 224
height: 224
fov_deg: 90
max_steps_walkthrough: 250
max_steps_unshuffle: 500
# Task subsets of the split (null: all); the easy preset uses them.
room_types: null
episode_indices: null
# Add the SemanticMapTransform top-down map to PPO's observations ("VRR + Map").
map: false
