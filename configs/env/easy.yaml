# The easy preset: a sanity task on which end-to-end PPO must learn before its numbers on
# the full benchmark mean anything (docs/baselines.md). Bathrooms (the smallest rooms,
# 3-4.5 m a side), RoomR episode indices 0, 2, 4, 6, 8 (exactly one moved object, no
# openable changed), short phases. 100 train, 25 val and 25 test tasks.
width: 64
height: 64
fov_deg: 90
max_steps_walkthrough: 40
max_steps_unshuffle: 80
room_types: [bathroom]
episode_indices: [0, 2, 4, 6, 8]
# Add the SemanticMapTransform top-down map to PPO's observations ("VRR + Map").
map: false
