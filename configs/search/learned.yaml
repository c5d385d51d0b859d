# The imitation-trained search (train.py algo=bc writes one); goals drawn from its softmax
# over the reachable cells.
name: learned
checkpoint: checkpoints/search.pt
# Navigation goals per phase (paper: 5).
goals_per_phase: 5
# Take the most likely cell instead of sampling.
argmax: false
# The logits are divided by this before the softmax.
temperature: 1.0
